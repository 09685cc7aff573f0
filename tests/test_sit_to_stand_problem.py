"""Rising from a chair posed as a Problem (musclesim.tasks.sit_to_stand): its end points are
the model's own static states and its constraints hold where they must. Oracles: the standing
procedure's state is quiet standing (zero terminal residual), the seated equilibrium is an
admissible start (every path row <= 0), the criteria equal their goals per kg."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import musclesim as ms
import musclesim.tasks.sit_to_stand as sts_package
from musclesim.errors import MusclesimError
from musclesim.goals import ForceRate
from musclesim.tasks.sit_to_stand import CRITERIA, build_problem


@pytest.fixture(scope="module")
def sts():
    return build_problem(ms.load_model(), "force-rate")


def _num(v) -> np.ndarray:
    return np.asarray(ca.DM(v), float).ravel()


def test_quiet_standing_meets_the_terminal_conditions(sts):
    """The standing state is static: upright angles, q' = 0 and q'' = 0 (within the smoothed
    twin's departure from the exact model, which the standing state was solved on)."""
    p = sts.problem
    res = _num(p.terminal_equality(p.final_time, ca.DM(sts.model.standing_state())))
    nq = sts.model.nq
    assert res.size == 3 + 2 * nq
    np.testing.assert_allclose(res[:3 + nq], 0.0, atol=1e-12)
    assert np.max(np.abs(res[3 + nq:])) < 0.1  # rad/s^2: the smoothed heel law and seat
    # and the seated state is far from it
    assert np.max(np.abs(_num(p.terminal_equality(p.final_time, ca.DM(sts.problem.x0))))) > 1.0


def test_the_seated_start_is_admissible(sts):
    """Every path row <= 0 in the seated state under its own activations: the toe pushes, the
    foot does not slip, every joint and fibre inside its range."""
    m = sts.model
    u = sts.problem.x0[m.slices["activation"]]
    rows = _num(sts.problem.path_control_inequality(0.0, ca.DM(sts.problem.x0), ca.DM(u)))
    assert np.all(rows <= 1e-9), rows
    assert m.seat is not None and m.seat_reaction(sts.problem.x0)[1] > 0.5 * m.body_weight


def test_criterion_is_the_goal_per_kg(sts):
    m = sts.model
    rng = np.random.default_rng(4)
    x = sts.problem.x0.copy()
    x[m.nq:2 * m.nq] = rng.normal(0.0, 0.5, m.nq)
    u = rng.uniform(0.0, 1.0, m.nu)
    L = float(_num(sts.problem.running_cost(0.0, ca.DM(x), ca.DM(u)))[0])
    goal = ForceRate(m, smoothing=1.0)
    assert L == pytest.approx(float(goal.rate(0.0, x, u, goal.namespace())) / m.total_mass,
                              rel=1e-9)


def test_unknown_criterion_is_named():
    with pytest.raises(MusclesimError) as info:
        build_problem(ms.load_model(), "enrgy")
    msg = str(info.value)
    assert "did you mean 'energy'?" in msg and all(c in msg for c in CRITERIA)


@pytest.mark.parametrize("argv, says", [
    (["--criteria", "efort"], "did you mean 'effort'?"),
    (["--meshes", "20,x"], "--meshes '20,x': give comma-separated counts"),
    (["--meshes", "0"], "every count must be >= 1"),
    (["--criteria", ","], "give at least one of energy"),
])
def test_the_command_names_bad_arguments(argv, says, capsys):
    from musclesim.cli import main

    assert main(["sit-to-stand", *argv]) == 2
    assert says in capsys.readouterr().err


def test_the_guess_passes_through_its_keyframes(sts):
    """The lean-then-rise guess (keyframe_motion): seated at t = 0, standing at t_f, the hip at
    the lean at 35 % of the time and the ankle at 25 deg at 60 %, joint velocities the slopes
    of the angles (finite differences of the angles)."""
    from musclesim.tasks.sit_to_stand.problem import ANKLE, LEAN

    g, m, T = sts.guess, sts.model, sts.problem.final_time
    still = np.r_[0:m.nq, 2 * m.nq:m.nx]  # angles and muscle states (velocities are slopes)
    np.testing.assert_allclose(g.x[0, still], sts.problem.x0[still], atol=1e-12)
    np.testing.assert_allclose(g.x[-1, :m.nq], m.standing_state()[:m.nq], atol=1e-12)
    hip, ankle = m.joint_index["hip"], m.joint_index["ankle"]
    assert np.interp(0.35 * T, g.t, g.x[:, hip]) == pytest.approx(LEAN, abs=1e-9)
    assert np.interp(0.6 * T, g.t, g.x[:, ankle]) == pytest.approx(ANKLE, abs=1e-9)
    k = 5  # inside a linear piece: the velocity is the slope
    slope = (g.x[k + 1, hip] - g.x[k - 1, hip]) / (g.t[k + 1] - g.t[k - 1])
    assert g.x[k, m.nq + hip] == pytest.approx(slope, rel=1e-9)


@pytest.mark.parametrize("kwargs, says", [
    ({"knots": {"hipp": [(0.5, 1.0)]}}, "did you mean 'hip'?"),
    ({"knots": {"hip": [(0.6, 1.0), (0.4, 1.0)]}}, "in increasing order"),
    ({"knots": {"hip": [(1.0, 1.0)]}}, "must lie in (0, 1)"),
    ({"hold": 1.0}, "0 <= hold < 1"),
])
def test_keyframe_motion_names_bad_keyframes(kwargs, says):
    from musclesim.errors import UsageError
    from musclesim.model.motion import keyframe_motion

    m = ms.load_model()
    x = m.standing_state()
    with pytest.raises(UsageError) as info:
        keyframe_motion(m, x, x, 1.0, **kwargs)
    assert says in str(info.value)


def test_the_task_is_posed_in_under_100_lines():
    """Issue 19's measure of a declarative task: problem, goal choice and outputs of the
    sit-to-stand (every line of its package, docstrings included) under 100 lines."""
    package = Path(sts_package.__file__).parent
    lines = {f.name: len(f.read_text().splitlines()) for f in package.glob("*.py")}
    assert sum(lines.values()) < 100, lines
