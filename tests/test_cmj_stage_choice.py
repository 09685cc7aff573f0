"""The staged jump solve never returns an infeasible stage when a feasible one exists
(issue: from a slow start it returned a 39.38 cm stage that failed friction over a feasible
37.40 cm one)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from musclesim.tasks.cmj import strategy
from musclesim.tasks.cmj.problem import PATH_EPSILON


def _sol(height: float, path_integral: float, tf: float = 0.6, terminal: float = 0.0):
    """A stand-in Solution: J = -height, the summed path row = integral - epsilon, the largest
    violation of any row (path or ``terminal``) as max_violation."""
    return SimpleNamespace(J=-height, tf=tf, z=np.r_[np.zeros(8 * 3), 1.0],
                           constraints={"path": np.array([path_integral - PATH_EPSILON])},
                           max_violation=max(path_integral - PATH_EPSILON, terminal, 0.0))


def test_a_terminal_violation_makes_a_stage_infeasible():
    """Seen: SLSQP stopped a quick stage at |F_h(t_f)| = 0.047 BW with the path integral met;
    it counted as feasible and the run failed its audit."""
    assert strategy.feasible(_sol(1.37, 0.0))
    bad = _sol(1.38, 0.0, terminal=0.027)
    assert not strategy.feasible(bad)
    assert strategy.better(_sol(1.30, 0.0), bad)
    assert strategy.better(_sol(1.2, 0.0, terminal=0.001), bad)


def test_better_prefers_feasible_then_height_then_violation():
    feasible_low, feasible_high = _sol(1.37, 0.0), _sol(1.38, PATH_EPSILON)
    infeasible_high, infeasible_less = _sol(1.39, 100 * PATH_EPSILON), _sol(1.2, 2 * PATH_EPSILON)
    assert strategy.better(feasible_low, infeasible_high)
    assert not strategy.better(infeasible_high, feasible_low)
    assert strategy.better(feasible_high, feasible_low)
    assert not strategy.better(feasible_low, feasible_high)
    assert strategy.better(infeasible_less, infeasible_high)


def test_resampled_stage_replaces_an_infeasible_stage(monkeypatch):
    stage1 = _sol(1.3938, 50 * PATH_EPSILON)  # higher, fails the path constraints
    stage2 = _sol(1.3740, 0.5 * PATH_EPSILON)  # lower, feasible
    monkeypatch.setattr(strategy, "_stage", lambda *a, **k: (stage2, {"stage": "event-2"}))
    cmj = SimpleNamespace(model=SimpleNamespace(nu=8))
    kept, _ = strategy._resampled_stage(cmj, "event-2", stage1, 1.1, nodes=3)
    assert kept is stage2
    # and a feasible stage is not replaced by a higher infeasible one
    monkeypatch.setattr(strategy, "_stage", lambda *a, **k: (stage1, {"stage": "event-3"}))
    kept, _ = strategy._resampled_stage(cmj, "event-3", stage2, 1.15, nodes=3)
    assert kept is stage2


def test_resample_nodes_keeps_a_linear_control_linear():
    """Oracle: a control linear in time on [0, T_from] is sampled on the new nodes exactly
    (linear interpolation of a linear function), then held at its last value past T_from."""
    from musclesim.ocp.continuation import map_starts, resample_nodes

    nu, n_from, n_to, T0, T1 = 2, 5, 9, 1.0, 0.8
    t0 = np.linspace(0.0, T0, n_from)
    z = np.r_[0.2 + 0.5 * t0, 1.0 - 0.3 * t0, T0]
    out = resample_nodes(z, nu, n_from, T0, T1, n_to)
    t1 = np.linspace(0.0, T1, n_to)
    np.testing.assert_allclose(out[:-1], np.r_[0.2 + 0.5 * t1, 1.0 - 0.3 * t1], atol=1e-15)
    assert out[-1] == T1
    longer = resample_nodes(z, nu, n_from, T0, 2.0, 3)  # nodes at 0, 1, 2 s: 2 s is held
    np.testing.assert_allclose(longer[:3], [0.2, 0.7, 0.7])
    import pytest

    with pytest.raises(ValueError, match="expected nu"):
        resample_nodes(z[:-1], nu, n_from, T0, T1, n_to)
    from concurrent.futures import ThreadPoolExecutor

    assert map_starts(lambda a, b: a * b, [(1, 2), (3, 4)]) == [2, 12]
    with ThreadPoolExecutor(2) as ex:  # through an executor: the same results, in order
        assert map_starts(lambda a, b: a * b, [(1, 2), (3, 4), (5, 6)], ex) == [2, 12, 30]
