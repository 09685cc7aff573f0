"""Fast forward simulation (musclesim.integrate.fastsim): same numbers as ``simulate``,
convergence to Radau.

* the compiled fixed-grid simulation equals ``simulate(..., scheme="rosenbrock")`` at the same
  step, lift-off included (to 1e-9), and the C-compiled step equals the casadi VM step;
* the structured exact-Jacobian ROS2 step equals a dense ``numpy.linalg.solve`` of the same W;
* towards a Radau reference (rtol 1e-9) on a smooth, contact-preserving excitation: the exact-
  Jacobian ROS2 shows order 2 on every state; the diagonal-W ROS2 is order 2 on the activations
  (where its W is exact) and converges more slowly (order reduction) on the coupled states.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import musclesim as ms
from musclesim.integrate.exact_rosenbrock import exact_rosenbrock_step
from musclesim.integrate.fastsim import FastSimulator
from musclesim.integrate.reference import radau_reference
from musclesim.integrate.rosenbrock import GAMMA
from musclesim.native.compiled import compilation_enabled, compile_function
from musclesim.tasks.cmj import countermovement_profile

T_SMOOTH = 0.25


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


@pytest.fixture(scope="module")
def x0(model):
    return model.standing_state()


def smooth_excitation(model, x0):
    """A smooth (C∞) small relaxation from the standing activations: the heel stays down and no
    tendon goes slack, so the only non-smoothness of the model is never met."""
    a0 = model.unpack(x0).a.copy()
    w = np.array([1.0, 0.5, 1.0, 0.0, 1.0, 0.3, 0.5, 1.0])

    def u(t: float) -> np.ndarray:
        return a0 - 0.01 * np.sin(np.pi * t / T_SMOOTH) ** 2 * w

    return u


@pytest.fixture(scope="module")
def radau(model, x0):
    u = smooth_excitation(model, x0)
    return radau_reference(model, x0, u, T_SMOOTH, t_eval=np.linspace(0.0, T_SMOOTH, 11),
                           rtol=1e-9, stop_at_liftoff=False)


def test_same_numbers_as_simulate_to_liftoff(model, x0) -> None:
    prof = countermovement_profile(model)
    ref = ms.simulate(model, x0, prof, 1.2, dt=5e-4, scheme="rosenbrock")
    sim = FastSimulator.for_step(model, 1.2, 5e-4)
    assert sim.steps == 2400
    fast = sim.simulate(x0, prof, 1.2)
    assert "liftoff" in ref.events
    assert fast.events["liftoff"] == pytest.approx(ref.events["liftoff"], abs=1e-12)
    assert fast.x.shape == ref.x.shape
    scale = np.r_[np.ones(2 * model.nq + model.n_muscles), model.muscles.F0]
    np.testing.assert_allclose(fast.x / scale, ref.x / scale, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.t, ref.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.u, ref.u, rtol=0, atol=1e-12)


def test_full_grid_without_liftoff_equals_simulate(model, x0) -> None:
    u = smooth_excitation(model, x0)
    ref = ms.simulate(model, x0, u, T_SMOOTH, dt=T_SMOOTH / 100, stop_at_liftoff=False)
    fast = FastSimulator(model, 100).simulate(x0, u, T_SMOOTH, stop_at_liftoff=False)
    np.testing.assert_allclose(fast.x, ref.x, rtol=1e-11, atol=1e-11)


@pytest.mark.skipif(not compilation_enabled(), reason="no C compiler")
def test_compiled_equals_vm(model, x0) -> None:
    prof = countermovement_profile(model)
    a = FastSimulator(model, 600, compile=True)
    b = FastSimulator(model, 600, compile=False)
    assert a.compiled and not b.compiled
    ga, gb = a.grid(x0, prof, 0.6), b.grid(x0, prof, 0.6)
    np.testing.assert_allclose(ga.x, gb.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ga.fv, gb.fv, rtol=1e-12, atol=1e-9)


def test_compilation_falls_back_to_the_vm(monkeypatch, tmp_path, model) -> None:
    f = model.symbolic.grf
    monkeypatch.setenv("MUSCLESIM_CACHE", str(tmp_path))
    monkeypatch.setenv("MUSCLESIM_COMPILE", "0")
    assert compile_function(f) is f
    monkeypatch.setenv("MUSCLESIM_COMPILE", "1")
    monkeypatch.setenv("MUSCLESIM_CC", "false")  # a "compiler" that always fails
    assert compile_function(f) is f
    with pytest.raises(RuntimeError):
        compile_function(f, required=True)


def test_exact_step_equals_dense_solve(model, x0) -> None:
    S = model.symbolic
    step = exact_rosenbrock_step(model, hold_slack=False)
    xs, us = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    jac = ca.Function("J", [xs, us], [ca.jacobian(S.rhs(xs, us), xs)])
    prof = countermovement_profile(model)
    traj = ms.simulate(model, x0, prof, 0.5, dt=5e-4)
    h = 5e-4
    for k in (0, 650, 900):
        x, u0, u1 = traj.x[k], prof(traj.t[k]), prof(traj.t[k] + h)
        W = np.eye(model.nx) - GAMMA * h * np.asarray(jac(x, u0))
        k1 = np.linalg.solve(W, np.asarray(S.rhs(x, u0)).ravel())
        k2 = np.linalg.solve(W, np.asarray(S.rhs(x + h * k1, u1)).ravel() - 2.0 * k1)
        dense = x + 1.5 * h * k1 + 0.5 * h * k2
        got = np.asarray(step(x, u0, u1, h)).ravel()
        np.testing.assert_allclose(got, dense, rtol=1e-11, atol=1e-11)


def _errors(model, x0, radau, scheme: str, steps: tuple[int, ...]) -> list[dict[str, float]]:
    u = smooth_excitation(model, x0)
    out = []
    for N in steps:
        g = FastSimulator(model, N, scheme=scheme).grid(x0, u, T_SMOOTH)
        E = np.abs(g.x[:: N // 10] - radau.x)
        out.append({k: float(E[:, s].max()) for k, s in model.slices.items()})
    return out


def _orders(errs: list[dict[str, float]], key: str) -> np.ndarray:
    e = np.array([d[key] for d in errs])
    return np.log2(e[:-1] / e[1:])


def test_exact_jacobian_scheme_is_second_order(model, x0, radau) -> None:
    errs = _errors(model, x0, radau, "rosenbrock-exact", (100, 200, 400))
    for key in ("q", "qdot", "activation", "tendon_force"):
        np.testing.assert_allclose(_orders(errs, key), 2.0, atol=0.2, err_msg=key)


def test_diagonal_scheme_converges(model, x0, radau) -> None:
    errs = _errors(model, x0, radau, "rosenbrock", (400, 800, 1600))
    # where its W is exact (the activations: a scalar, decoupled stiff term) the order is 2
    np.testing.assert_allclose(_orders(errs, "activation"), 2.0, atol=0.1)
    # on the coupled states the neglected off-diagonal Jacobian reduces the observed order at
    # these steps (0.6 - 0.16 ms); it still converges, and faster as h shrinks
    for key in ("q", "qdot", "tendon_force"):
        p = _orders(errs, key)
        assert np.all(p > 0.9) and p[-1] > p[0], (key, p)
    # and the exact-Jacobian scheme is more accurate at the same step
    exact = _errors(model, x0, radau, "rosenbrock-exact", (400,))[0]
    assert exact["q"] < errs[0]["q"] / 10
