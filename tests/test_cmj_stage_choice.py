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
