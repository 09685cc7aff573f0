"""Generated chain models (musclesim.tasks.generated): files load, the casadi twin equals the
Pinocchio model, the initial state is in isometric tendon equilibrium, the problem shoots."""

from __future__ import annotations

import numpy as np

import musclesim as ms
from musclesim.ocp import ParameterOptimization, evaluate_gradient
from musclesim.tasks.cmj import rosenbrock_scheme
from musclesim.tasks.generated import chain_initial_state, chain_problem, write_chain_model


def test_generated_chain(tmp_path) -> None:
    toml = write_chain_model(tmp_path, 6, 13)
    model = ms.load_model(toml)
    assert (model.nq, model.n_muscles) == (6, 13)
    assert abs(model.total_mass - 78.0) < 1e-9
    x0 = chain_initial_state(model)
    s = model.unpack(x0)
    assert np.all(s.F > 0) and np.allclose(s.a, model.activation.a_min)
    spans = [int(np.count_nonzero(np.abs(r) > 1e-9)) for r in model.moment_arms(s.q)]
    assert spans.count(2) == 13 // 3 and set(spans) == {1, 2}
    u = np.full(model.nu, model.activation.a_min)
    f = model.rhs(0.0, x0, u)
    np.testing.assert_allclose(model.symbolic.rhs_numpy(0.0, x0, u), f, rtol=1e-9, atol=1e-8)
    # isometric tendon equilibrium: dF_T/dt = 0 at q̇ = 0
    sl = model.slices
    np.testing.assert_allclose(f[sl["tendon_force"]], 0.0, atol=1e-6 * model.muscles.F0.max())
    m = ParameterOptimization(nodes=3, steps=40, scheme=rosenbrock_scheme(model),
                              gradient="exact", path_constraints="integral", verbose=False)
    z = np.r_[np.full(3 * model.nu, 0.05), 0.05]
    out = evaluate_gradient(chain_problem(model, x0), m, z)
    assert out["ok"] and np.all(np.isfinite(out["dJ"]))
