"""Batched forward differences on SIMD lanes (musclesim.native.lane_fd) of the lift-off shooting.

Oracle: the exact reverse-sweep gradient (itself checked against central differences in
test_liftoff.py and against casadi in test_sweeps.py); and exact zeros where a perturbation
starts after lift-off.
"""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.native.compiled import compilation_enabled

pytestmark = pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")

NODES, STEPS, T = 6, 800, 1.0


@pytest.fixture(scope="module")
def setup(liftoff_small):
    return liftoff_small.model, liftoff_small.native, liftoff_small.z0


def test_lane_finite_differences_match_the_exact_gradient(setup):
    """Forward differences on SIMD lanes (prefix sharing, per-lane lift-off) against the exact
    reverse-sweep gradient: forward-difference error O(h) + O(eps/h) ~ 1e-6 relative."""
    model, native, z0 = setup
    J, P, t_lo, O = native.evaluate(z0)
    gJ, _ = native.gradients(z0, O)
    fJ, _ = native.fd_gradients(z0)
    assert np.linalg.norm(fJ - gJ) / np.linalg.norm(gJ) < 1e-4
    # nodes whose support starts after lift-off change nothing before it: exactly zero
    tau = np.linspace(0.0, 1.0, NODES)
    late = np.flatnonzero(tau[:-1] * T > t_lo + 1e-9) + 1  # node j acts from tau[j-1] on
    for j in late:
        assert np.all(fJ[j:NODES * model.nu:NODES] == 0.0)
    # the fast-math kernel is linked without -ffast-math: no flush-to-zero for the process
    assert np.float64(1e-300) * np.float64(1e-10) > 0.0
    lanes = native.lane_fd
    assert 0 < lanes.lane_steps < (NODES * model.nu + 2) * STEPS  # prefix sharing saved steps


def test_solve_with_lane_fd_follows_the_exact_gradient_solve(setup):
    """A few SLSQP iterations with forward differences (the paper's Fig. 1 step 4) take the
    same path as with the exact gradient, to the FD error."""
    from musclesim.tasks.liftoff import solve_liftoff

    model, native, z0 = setup
    z = z0.copy()
    z[:-1] = np.clip(z[:-1], 0.0, 1.0)
    kw = dict(nodes=NODES, steps=STEPS, horizon_bounds=(T, T), max_iter=3, verbose=False,
              shooting=native)
    r_ex, _ = solve_liftoff(model, z, **kw)
    r_fd, _ = solve_liftoff(model, z, gradient="fd", **kw)
    assert r_fd.J > native.evaluate(z)[0]
    assert r_fd.J == pytest.approx(r_ex.J, abs=1e-4)
    with pytest.raises(ValueError, match="gradient"):
        solve_liftoff(model, z, gradient="central", **kw)
