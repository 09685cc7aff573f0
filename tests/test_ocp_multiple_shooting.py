"""Multiple shooting (:mod:`musclesim.ocp.multiple_shooting`): exact derivatives against
central differences, and the optimum of single shooting's parameterisation reproduced."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from _ocp_problems import minimum_time

from musclesim.errors import MusclesimError
from musclesim.ocp import ParameterOptimization, Problem, solve
from musclesim.ocp.multiple_shooting import (
    MultipleShooting,
    SegmentedShooting,
    solve_multiple_shooting,
)

ROOT = Path(__file__).resolve().parents[1]


def _leondes_wu():
    spec = importlib.util.spec_from_file_location("leondes_wu", ROOT / "examples" / "leondes_wu.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.build_problem(backend="casadi")


def _min_time() -> Problem:
    """The minimum-time problem with its speed limited to 0.9 m/s (an integral path
    constraint, Eqs. 12-15, so that its rows are differentiated)."""
    return minimum_time(speed_limit=0.9)


PO = ParameterOptimization(nodes=21, steps=400, scheme="rk4", verbose=False, tol=1e-11,
                           max_iter=300)


@pytest.mark.parametrize("problem", [_leondes_wu, _min_time])
def test_derivatives_equal_central_differences(problem):
    p = problem()
    ms = SegmentedShooting(p, MultipleShooting(segments=5, shooting=PO))
    rng = np.random.default_rng(1)
    z = np.clip(ms.tr.guess + rng.uniform(-0.3, 0.3, ms.nz), ms.tr.lb, ms.tr.ub)
    w = ms.guess_from(z)
    w[ms.nz:] += rng.normal(0, 0.1, w.size - ms.nz)  # off the continuous trajectory
    gJ, Je, Ji = ms.split_derivatives(w)
    h = 1e-6
    for i in range(w.size):
        wp, wm = w.copy(), w.copy()
        wp[i] += h
        wm[i] -= h
        (Jp, ep, ip), (Jm, em, im) = ms.functions(wp), ms.functions(wm)
        assert gJ[i] == pytest.approx((Jp - Jm) / (2 * h), rel=1e-5, abs=1e-6)
        np.testing.assert_allclose(Je[:, i], (ep - em) / (2 * h), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(Ji[:, i], (ip - im) / (2 * h), rtol=1e-5, atol=1e-6)


def test_leondes_wu_optimum_equals_single_shooting():
    """The same parameterisation, grid and scheme: the same optimum, to the NLP tolerance."""
    p = _leondes_wu()
    single = solve(p, PO)
    for K in (1, 4, 10):
        multi = solve(p, MultipleShooting(segments=K, shooting=PO))  # the front door
        assert multi.success, multi.message
        assert multi.J == pytest.approx(single.J, rel=1e-8)
        assert multi.J == pytest.approx(5.9886, abs=1e-4)  # the 21-node optimum
        assert multi.info["continuity_max"] < 1e-7


def test_minimum_time_double_integrator_is_exact():
    """Two constant pieces (the bang-bang optimum is one of them) and RK4, which integrates
    piecewise-constant accelerations exactly: T = 2 s to the NLP tolerance."""
    p = minimum_time()
    po = ParameterOptimization(nodes=2, parameterization="constant", steps=40, scheme="rk4",
                               verbose=False, tol=1e-12, max_iter=200)
    sol = solve_multiple_shooting(p, MultipleShooting(segments=4, shooting=po),
                                  np.array([0.5, -0.5, 1.5]))
    assert sol.success, sol.message
    assert sol.tf == pytest.approx(2.0, rel=1e-7)
    assert np.allclose(sol.z[:2], [1.0, -1.0], atol=1e-7)


def test_what_it_cannot_do_is_named():
    from test_ocp_event_time import push_off

    with pytest.raises(MusclesimError, match="EventTime has no multiple-shooting form"):
        SegmentedShooting(push_off("casadi"), MultipleShooting(shooting=PO))
    with pytest.raises(MusclesimError, match="segments"):
        MultipleShooting(segments=0)
    with pytest.raises(MusclesimError, match="nodal controls"):
        MultipleShooting(shooting=ParameterOptimization(parameterization="switching"))


def test_a_stalled_run_stops_and_returns_its_best_feasible_iterate():
    """With stall_iterations the run stops once that many iterations have not improved the
    best feasible iterate by more than stall_tol; the point returned is that iterate (feasible,
    the lowest feasible J of the history), and with a loose stall_tol it stops long before
    SLSQP's own test while its J stays within stall_tol of the true 21-node optimum."""
    p = _leondes_wu()
    full = solve(p, MultipleShooting(segments=4, shooting=PO))
    method = MultipleShooting(segments=4, shooting=PO, stall_iterations=3, stall_tol=1e-3)
    sol = solve(p, method)
    assert "stalled" in sol.message
    assert sol.nit < full.nit
    assert sol.max_violation <= method.feasibility_tol()
    feasible = [h["J"] for h in sol.history if h["max_violation"] <= method.feasibility_tol()]
    assert sol.J == pytest.approx(min(feasible), rel=1e-12)
    assert sol.J == pytest.approx(5.9886, rel=2e-3)
    with pytest.raises(MusclesimError, match="stall_iterations"):
        MultipleShooting(stall_iterations=0)


def test_objective_scale_changes_the_path_not_the_optimum():
    """SLSQP on objective_scale J (its ftol scaled with it) reaches the same 21-node
    Leondes-Wu optimum; J and the solution are reported unscaled."""
    p = _leondes_wu()
    po = ParameterOptimization(nodes=21, steps=400, scheme="rk4", verbose=False, tol=1e-13,
                               max_iter=300)
    sol = solve(p, MultipleShooting(segments=4, shooting=po, objective_scale=0.01))
    assert sol.success, sol.message
    assert sol.J == pytest.approx(5.9886, abs=1e-4)
    assert sol.info["continuity_max"] < 1e-7
    with pytest.raises(MusclesimError, match="objective_scale"):
        MultipleShooting(objective_scale=0.0)
