"""The engines of the step map (musclesim.ocp.engines): compiled C sweeps against casadi's VM, on
the countermovement jump's step, and the jump's shooting on each engine.

Oracles: casadi's own evaluation of the same step (``mapaccum`` in its VM, the LoopEngine, and its
reverse derivative by ``jtimes`` / ``ca.gradient`` of a seeded sum), which is independent of the C
driver loops; the jump shooting's compiled value and exact gradient against its casadi-VM path,
whose gradient is itself checked against central differences in ``test_cmj_event_problem.py``;
and, on the full-size map, central differences.
"""

from __future__ import annotations

import numpy as np
import pytest

from musclesim.native.compiled import compilation_enabled
from musclesim.ocp import evaluate, evaluate_gradient
from musclesim.ocp.engines import CompiledEngine, LoopEngine
from musclesim.tasks import cmj as C

pytestmark = pytest.mark.skipif(not compilation_enabled(), reason="needs a C compiler")


@pytest.fixture(scope="module")
def jump(jump_small):
    return jump_small


def _random_controls(jump, n: int, rng) -> np.ndarray:
    """n step inputs c = [t, h, u(t_k), u(t_k + h)] of the jump's step map."""
    m = jump.model.nu
    h = jump.T / jump.steps
    return np.column_stack([h * np.arange(n), np.full(n, h),
                            0.3 + 0.2 * rng.random((n, 2 * m))])


def test_forward_and_reverse_sweeps_equal_casadi(jump):
    import casadi as ca

    sh = jump.sh_compiled
    step, y0 = sh.map.step, sh.map.y0
    rng = np.random.default_rng(1)
    n = 120
    Cm = _random_controls(jump, n, rng)
    assert Cm.shape[1] == sh.map.nc
    comp, loop = CompiledEngine(step, 2), LoopEngine(step, n, 2)
    Y, O, done = comp.forward(y0, Cm)
    Yv, Ov, done_v = loop.forward(y0, Cm)
    assert done == done_v == n
    # not bitwise: -O3 -march=native contracts a*b+c into FMAs (last-bit differences)
    np.testing.assert_allclose(Y[:n + 1], Yv, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(O[:n], Ov, rtol=1e-10, atol=1e-10)

    seeds = rng.standard_normal((n, sh.map.no, 2))
    Cbar = comp.reverse(Y, Cm, seeds)
    Cbar_v = loop.reverse(Yv, Cm, seeds)
    np.testing.assert_allclose(Cbar, Cbar_v, rtol=1e-10, atol=1e-10 * abs(Cbar_v).max())
    # seeds on the first rows only (the engines' use after an event)
    Cbar5 = comp.reverse(Y, Cm, seeds[:5])
    np.testing.assert_allclose(Cbar5, loop.reverse(Yv, Cm, seeds[:5]), rtol=1e-10,
                               atol=1e-10 * abs(Cbar5).max())

    # the C sweeps with an adjoint of the final state too, against ca.gradient of a seeded sum
    sw = comp.sweeps
    lam_n = rng.standard_normal((sw.ny, 2))
    Cbar, lam0 = sw.reverse(Y, Cm, seeds, lam=lam_n)
    acc = step.mapaccum(n)
    y = ca.MX.sym("y", sw.ny)
    Cs = ca.MX.sym("C", sw.nc, n)
    Ys, Os = acc(y, Cs)
    for j in range(2):
        L = ca.sum1(ca.sum2(Os * ca.DM(seeds[:, :, j].T))) + ca.dot(Ys[:, -1], ca.DM(lam_n[:, j]))
        g = ca.Function("g", [y, Cs], [ca.gradient(L, Cs), ca.gradient(L, y)])
        gC, gy = (np.asarray(v, float) for v in g(y0, Cm.T))
        np.testing.assert_allclose(Cbar[:, :, j], gC.T, rtol=1e-10, atol=1e-10 * abs(gC).max())
        np.testing.assert_allclose(lam0[:, j], gy.ravel(), rtol=1e-10, atol=1e-10 * abs(gy).max())


@pytest.mark.parametrize("engine", ["compiled", "loop"])
def test_forward_stops_one_point_after_the_first_sign_change(jump, engine):
    sh = jump.sh_compiled if engine == "compiled" else jump.sh_loop
    Cm = sh.controls.values(jump.z0)
    R = jump.steps + 1  # the grid points, the last one by the zero-length step
    assert Cm.shape[0] == R and sh.stop_row == sh.map.rows["signal"].start
    _, O_all, done_all = sh.engine.forward(sh.map.y0, Cm)
    _, O, done = sh.engine.forward(sh.map.y0, Cm, stop_row=sh.stop_row)
    assert done_all == R and done < R
    fv = O_all[:, sh.stop_row]
    k = int(np.flatnonzero((fv[:-1] > 0) & (fv[1:] <= 0))[0]) + 1
    assert done == k + 1
    np.testing.assert_array_equal(O[:done], O_all[:done])


def test_compiled_shooting_equals_the_casadi_vm_path(jump):
    z0 = jump.z0
    n = evaluate_gradient(jump.problem, jump.compiled, z0)
    v = evaluate_gradient(jump.problem, jump.loop, z0)
    assert n["ok"] and v["ok"]
    assert n["J"] == pytest.approx(v["J"], rel=1e-12)
    assert jump.sh_compiled.event_time(z0) == pytest.approx(jump.sh_loop.event_time(z0),
                                                            rel=1e-12)
    assert n["c"][2] + C.PATH_EPSILON == pytest.approx(v["c"][2] + C.PATH_EPSILON, rel=1e-9,
                                                       abs=1e-15)
    np.testing.assert_allclose(n["dJ"], v["dJ"], rtol=1e-9, atol=1e-10 * abs(v["dJ"]).max())
    np.testing.assert_allclose(n["dc"], v["dc"], rtol=1e-7,
                               atol=1e-9 * max(abs(v["dc"]).max(), 1e-12))
    # a gradient at another z than the last evaluation re-runs the forward sweep
    z1 = z0.copy()
    z1[1] += 0.01
    shc, shv = jump.sh_compiled, jump.sh_loop
    shc.evaluate(z0)
    J1, _, g1, _ = shc.exact(z1)
    Jv1, _, gv, _ = shv.exact(z1)
    assert J1 == pytest.approx(Jv1, rel=1e-12) and abs(J1 - n["J"]) > 1e-6  # z1's, not z0's
    np.testing.assert_allclose(g1, gv, rtol=1e-9, atol=1e-10 * abs(gv).max())


def test_nothing_lifts_off_is_a_failed_evaluation(jump):
    model = jump.model
    problem = jump.cmj.with_horizon(0.3).problem
    z = np.r_[np.full(jump.nodes * model.nu, 0.0), 0.3]  # passive for 0.3 s: no lift-off
    ev = evaluate(problem, jump.compiled, z)
    assert not ev["ok"][0] and np.isnan(ev["J"][0])
    assert "no falling zero crossing" in ev["errors"][0]
    r = evaluate_gradient(problem, jump.compiled, z)
    assert not r["ok"]
    from musclesim.ocp.transcription import transcribe

    assert np.isnan(transcribe(problem, jump.compiled).shooting.event_time(z))


def test_exact_gradient_of_the_full_cmj_map_matches_central_differences(model):
    """Issue 5 item 4 on the map the CMJ solve uses (21 nodes, 4200 steps, 169 variables): the
    exact reverse-sweep gradient agrees with central differences to 1e-5 relative (measured
    1.6e-8 with a 1e-6 step; a 1e-5 step can straddle the lift-off crossing moving to the next
    grid step, where J's derivative has a kink, and then differs by ~2e-3). The path-integral
    row's gradient to 2e-5 (measured 4.0e-6): its value carries ~1e-12 of rounding noise (a sum
    of 4200 steps' squared violations), which a 1e-6 step turns into ~2e-6 per component."""
    problem = C.build_problem(model).problem
    meth = C.method(model, nodes=21, steps=4200, verbose=False, engine="compiled")
    z0 = C.countermovement_guess(model, 21, 1.0)
    r = evaluate_gradient(problem, meth, z0)
    assert r["ok"]
    g, gP = r["dJ"], r["dc"][2]  # c = [|F_h(t_f)| rows (2), path integral]
    eps = 1e-6
    E = eps * np.eye(z0.size)
    ev = evaluate(problem, meth, np.concatenate([z0 + E, z0 - E]))
    assert np.all(ev["ok"])
    n = z0.size
    c = (ev["J"][:n] - ev["J"][n:]) / (2 * eps)
    cP = (ev["c"][:n, 2] - ev["c"][n:, 2]) / (2 * eps)
    assert np.linalg.norm(c - g) / np.linalg.norm(g) < 1e-5
    assert np.linalg.norm(cP - gP) / np.linalg.norm(gP) < 2e-5
