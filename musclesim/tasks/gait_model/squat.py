"""The quiet standing posture and a minimum-effort squat on :func:`~.model.gait_system`.

Standing (:func:`standing`): the static equilibrium of least effort near a neutral posture
(hips 3°, knees −5°, ankles 2°), both sides equal, joints within the anatomical ranges
(:meth:`OsimSystem.static_equilibrium`).

The squat (:func:`squat_problem`), a :class:`~musclesim.ocp.problem.Problem` (Eqs. 1-6):

* start: the standing equilibrium x_0 (Eq. 2), excitations free;
* end at t_f = ``duration`` (fixed) in the squatting equilibrium (the least-effort static
  equilibrium with the pelvis ``depth`` lower): every coordinate but pelvis_tx at its value,
  every speed zero and every activation at the equilibrium's, so that the model holds the
  squat after t_f with e = a (Eq. 3);
* on the way (Eq. 5, pointwise): every joint within :data:`~.model.ANATOMICAL_RANGES`;
* performance index (Eq. 6): the effort ∫ (Σ a_k² + u_lumbar² + w Σ e_k²) dt / t_f, w =
  :data:`EXCITATION_WEIGHT`, excitations and the lumbar control in their bounds. Effort on
  activations, as the sit-to-stand's effort criterion; the small excitation term only keeps
  e defined where a does not need it. On excitations alone (w = 1, no a²) the optimum
  chatters: seen at 100 and 200 intervals alike, 5-10 ms pulses of e up to 0.6 every ~25 ms
  in vasti and soleus. The activation law rises 4x faster than it falls (tau_a = 0.01 s,
  tau_d = 0.04 s), so a pulsed excitation holds a mean activation for less ∫ e² than a steady
  one (in the linearised law, a duty cycle of 1/3 costs 25 % less);
* the dynamics are the system's (rigid-tendon muscles, smoothed first-order activation,
  contact spheres) with OpenSim's fibre-force floor max(f, 0) smoothed over
  :data:`FORCE_SMOOTHING` (:meth:`OsimSystem.smoothed`): with the exact floor IPOPT did not
  converge in 1000 iterations on 50 intervals (violation 1.4e-3); the run checks the solution
  interval by interval on the exact system.

:func:`squat_guess` is the straight line between the standing equilibrium and a squatting one
(the same equilibrium with the pelvis ``depth`` lower), its speeds the line's slope.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ...errors import UsageError
from ...exchange.osim_system import OsimSystem, StaticEquilibrium
from ...ocp.problem import Problem
from ...trajectory import Trajectory
from .model import ANATOMICAL_RANGES

_DEG = math.pi / 180.0
#: the neutral posture the standing equilibrium is sought near (rad, m)
NEUTRAL = {"pelvis_ty": 0.94, "hip_flexion_r": 3 * _DEG, "hip_flexion_l": 3 * _DEG,
           "knee_angle_r": -5 * _DEG, "knee_angle_l": -5 * _DEG,
           "ankle_angle_r": 2 * _DEG, "ankle_angle_l": 2 * _DEG}
DEPTH = 0.10  #: m, how much lower the pelvis ends
DURATION = 1.0  #: s
#: weight of Σ e² beside Σ a² in the effort (module doc); *ours*
EXCITATION_WEIGHT = 0.01
#: width of the smoothed fibre-force floor in the NLP (F0 units); *ours*: a pulling fibre of
#: 0.01 F0 (minimum activation) is raised by w^2/(4 f) = 2.5e-5 F0, a fibre at zero force by
#: w/2 = 5e-4 F0 (2.5 N for the soleus)
FORCE_SMOOTHING = 1e-3


def _posture(system: OsimSystem, values: dict[str, float]) -> np.ndarray:
    return np.array([values.get(c, 0.0) for c in system.coordinate_names])


def standing(system: OsimSystem, *, pelvis_height: float | None = None) -> StaticEquilibrium:
    """The least-effort static equilibrium near :data:`NEUTRAL` (module doc), pelvis_tx at 0;
    ``pelvis_height`` fixes pelvis_ty (m) instead of leaving it free."""
    fixed = {"pelvis_tx": 0.0}
    guess = dict(NEUTRAL)
    if pelvis_height is not None:
        fixed["pelvis_ty"] = float(pelvis_height)
        guess["pelvis_ty"] = float(pelvis_height)
        # a deeper posture is sought near a proportionally flexed one
        drop = NEUTRAL["pelvis_ty"] - float(pelvis_height)
        k = max(drop, 0.0) / 0.1
        for s in "rl":
            guess[f"hip_flexion_{s}"] += k * 30 * _DEG
            guess[f"knee_angle_{s}"] -= k * 45 * _DEG
            guess[f"ankle_angle_{s}"] += k * 20 * _DEG
    return system.static_equilibrium(_posture(system, guess), fixed=fixed,
                                     equal=system.mirror_pairs(), bounds=ANATOMICAL_RANGES,
                                     posture_weight=1.0)


def _range_rows(system: OsimSystem):
    coords = system.coordinate_names
    rows = [(coords.index(c), lo, up) for c, (lo, up) in ANATOMICAL_RANGES.items()]

    def rows_of(t, x):
        return ca.vertcat(*[x[i] - up for i, _, up in rows], *[lo - x[i] for i, lo, _ in rows])
    return rows_of


def squat_problem(system: OsimSystem, start: StaticEquilibrium, end: StaticEquilibrium, *,
                  duration: float = DURATION) -> Problem:
    """The minimum-effort squat (module doc) from the equilibrium ``start`` to ``end`` (both
    of ``system``, the exact one), on the smoothed system."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise UsageError(f"squat: duration must be > 0 s, got {duration}")
    coords = system.coordinate_names
    n = system.nq
    held = [k for k, c in enumerate(coords) if c != "pelvis_tx"] + list(
        range(n, len(system.state_names)))
    target = ca.DM(end.state[held])
    f = system.smoothed(FORCE_SMOOTHING).rhs_function
    lo, up = system.control_bounds

    def end_at_rest(tf, x):
        return ca.vertcat(*[x[k] for k in held]) - target

    nm = len(system.muscles)

    def effort(t, x, u):
        a = system.split(x)[2]
        return (ca.sumsqr(a) + ca.sumsqr(u[nm:]) + EXCITATION_WEIGHT * ca.sumsqr(u[:nm])) \
            / duration

    return Problem(dynamics=lambda t, x, u: f(x, u), x0=start.state,
                   state_names=system.state_names, control_names=system.control_names,
                   final_time=float(duration), running_cost=effort,
                   terminal_equality=end_at_rest, path_state_inequality=_range_rows(system),
                   control_bounds=(lo, up), backend="casadi",
                   name=f"gait10dof18musc squat ({duration:g} s)")


def squat_guess(system: OsimSystem, start: StaticEquilibrium, end: StaticEquilibrium,
                duration: float = DURATION, samples: int = 41) -> Trajectory:
    """The straight line from ``start`` to ``end`` over ``duration`` (module doc)."""
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    n = system.nq
    X = start.state[None, :] + s[:, None] * (end.state - start.state)[None, :]
    X[:, n:2 * n] = (end.state[:n] - start.state[:n]) / duration
    U = start.control[None, :] + s[:, None] * (end.control - start.control)[None, :]
    return Trajectory(t, X, U, system.state_names, system.control_names)


def state_bounds(system: OsimSystem) -> dict[str, tuple[float, float]]:
    """Boxes that keep IPOPT's trial points where the model is defined: the file's coordinate
    ranges, speeds within ±20 rad/s (m/s), activations in [minimum_activation, 1]."""
    out: dict[str, tuple[float, float]] = {}
    for c in system.coordinate_names:
        out[f"q/{c}"] = tuple(float(v) for v in system.skeleton.coordinates[c].range)
        out[f"qdot/{c}"] = (-20.0, 20.0)
    for m in system.muscles:
        out[f"activation/{m.name}"] = (m.minimum_activation, 1.0)
    return out
