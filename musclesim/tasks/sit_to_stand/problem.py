"""Rising from a chair (the paper's second task): the seated state (the model's ``[seat]``,
GMAX wrapped at the hip: assets/README.md §11, §13) to quiet standing (ankle, knee, hip at the
standing angles, q̇ = q̈ = 0) in :data:`DURATION`; on the way the heel stays down (q_c ≤ 0),
the toe pushes, the foot does not slip, joints and fibres stay in range
(:meth:`musclesim.model.symbolic.SymbolicModel.validity_rows`); one of :data:`CRITERIA`/kg."""

import numpy as np

from ...errors import UsageError, closest
from ...goals import Effort, ForceRate, MetabolicEnergy
from ...model.model import Model, load_model
from ...model.motion import keyframe_motion
from ...ocp import Problem
from ...results.study import Posed

#: Movement time (s). *Ours*: a round 2 s (assets/README.md §14 lists published times).
DURATION = 2.0
#: Pandy, Garner & Anderson (1995) set energy against force-rate criteria; effort = Σ a².
CRITERIA = {"energy": lambda m, f: MetabolicEnergy(m, smoothing=f),
            "force-rate": lambda m, f: ForceRate(m, smoothing=f),
            "effort": lambda m, f: Effort(m, signal="activation", exponent=2.0)}
#: The guess (*ours*): seated to 35 % of the time while the hip flexes to a 125° lean, the
#: ankle at 25° dorsiflexion at 60 %, then on to standing; excitations 0.2.
LEAN, ANKLE = np.radians(125.0), np.radians(25.0)


def build_problem(model: Model | None = None, criterion: str = "energy", *,
                  duration: float = DURATION, smoothing: float = 1.0) -> Posed:
    """Pose the rise (module docstring) on ``model`` (default: the shipped one, its seat on)."""
    import casadi as ca

    if criterion not in CRITERIA:
        raise UsageError(f"sit-to-stand: unknown criterion '{criterion}' "
                         f"{closest(criterion, CRITERIA)}; valid: {', '.join(CRITERIA)}")
    model = load_model() if model is None else model
    model = model if model.seat is not None else model.with_seat()
    model = model if model.description.wraps else model.with_wraps()
    S, nq = model.smoothed(smoothing), model.nq
    x0, xs = model.seated_state(), model.standing_state()
    upright = [model.joint_index[r] for r in ("ankle", "knee", "hip")]

    def standing_still(tf, x):  # rad, rad/s, rad/s²
        return ca.vertcat(*[x[i] - xs[i] for i in upright], x[nq:2 * nq], S.accelerations(x))

    problem = Problem(
        dynamics=lambda t, x, u: S.rhs(x, u), x0=x0, state_names=model.state_names,
        control_names=model.control_names, final_time=float(duration),
        running_cost=CRITERIA[criterion](model, smoothing).running_cost(1.0 / model.total_mass),
        terminal_equality=standing_still,
        path_control_inequality=lambda t, x, u: S.validity_rows(x, u, heel_down=True),
        control_bounds=(np.zeros(model.nu), np.ones(model.nu)), backend="casadi",
        name=f"sit-to-stand ({criterion})")
    guess = keyframe_motion(model, x0, xs, duration, hold=0.35, knots={
        "hip": [(0.35, LEAN)], "ankle": [(0.35, x0[model.joint_index["ankle"]]), (0.6, ANKLE)]})
    return Posed(model, problem, guess, ends="stance")
