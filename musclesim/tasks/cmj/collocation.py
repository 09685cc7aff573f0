"""The countermovement jump by direct collocation (:mod:`musclesim.ocp.collocation`).

The same problem as the shooting's (:func:`.problem.build_problem`: Eqs. 33-35, the lift-off
event, the joint ranges and friction), posed on the smoothed twin of the model (the NLP needs
C2 dynamics) with the lift-off as a phase end at t_f <= :data:`HORIZON`. Solved on a coarse
mesh from a guess that knows nothing of jumping, then on finer meshes warm-started from the
coarser solution (:data:`MESHES`), and verified interval by interval with the exact model
(:func:`musclesim.integrate.reference.interval_defects`): a whole-motion re-simulation of the
slow countermovement falls over, however accurate the solution is.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from ...integrate.reference import interval_defects, verify_collocation
from ...model.model import Model
from ...model.motion import keyframe_motion
from ...ocp.collocation import DirectCollocation, solve_meshes
from ...ocp.solution import Solution
from ...ocp.solve import solve
from ...trajectory import Trajectory
from .problem import CMJ, build_problem

log = logging.getLogger("musclesim.tasks.cmj")

#: Upper bound of the lift-off time (s): the paper's model left the ground at 1.03 s, its
#: subjects at 1.1-1.3 s.
HORIZON = 2.0
#: Mesh intervals of the stages, each warm-started from the previous stage's solution (from a
#: generic guess the 20-interval stage finds the slow countermovement; on its own it is too
#: coarse: it reaches its t_f bound and 44-48 cm, which the finer meshes take back).
MESHES = (20, 50, 100)
#: The meshes with the paper's 21 nodal excitation values (each a multiple of 20 intervals).
NODAL_MESHES = (40, 100)
#: Where the path rows hold on the finest mesh (:class:`DirectCollocation` ``path_points``):
#: at every Radau point too. With the rows at the mesh points only, the start of the
#: countermovement pulled the toe down with 0.0107 BW between two of them (the audit allows
#: 0.01 BW; session 15); at every point the toe's largest pull is the rows' 0.005 BW slack.
#: The coarser meshes keep "mesh" (fewer rows while the motion is found).
FINAL_PATH_POINTS = "collocation"
#: Radau points per interval (3: the 5th-order scheme). With 2 (3rd order) the jump's 50- and
#: 100-interval meshes both reach the 2 s bound at 47.0 and 41.7 cm: the coarser scheme's
#: error is exploited.
DEGREE = 3
#: IPOPT's objective scaling factor for the jump (J in metres): J = -(COM height + v^2/2g) has
#: gradients of 1e-3-1e-1 per scaled variable against the O(1) defects, so unscaled IPOPT
#: spends its iterations regularising an indefinite Hessian (inertia corrections at 950 of
#: 990 iterations from standing still, N = 40) and creeping along the flat balancing
#: direction. Measured from standing still (u = 0.5, t_f 1 s), N = 40 -> 100 (session 15):
#: 1448 iterations unscaled, 731 at 10, 827 at 100; at 100 (with FINAL_PATH_POINTS) all five
#: generic starts of examples/cmj_collocation.py reach 39.639-39.652 cm (698-1034
#: iterations), where unscaled one of them stopped 1.2 cm lower.
OBJECTIVE_SCALE = 100.0
#: Multiple shooting stops after this many SLSQP iterations without a feasible improvement of
#: the jump height by more than 1e-5 of J (about 14 um): see MultipleShooting.stall_iterations.
STALL = 40
#: SLSQP's objective scale in the multiple shooting (MultipleShooting.objective_scale). Seeded
#: from the collocation optimum (session 15, five seeds): at 1 the continuity defects swung
#: between 1e-6 and 1e-1 for 600 iterations (violation 8e-4 at the end, 320 s); at 0.01 the
#: iterates stay feasible and within 0.3 mm of the best height by iteration 18-22.
MS_OBJECTIVE_SCALE = 0.01
#: The smoothing factor of the kinks (1: the widths documented beside each kink).
SMOOTHING = 1.0
#: A posture of a deep squat by joint role (rad; ankle dorsiflexion, knee extension, hip
#: flexion), the
#: "down" of the generic down-up guess: *our choice*, a round-number deep squat inside every
#: joint range.
SQUAT = {"ankle": math.radians(30.0), "knee": math.radians(-90.0), "hip": math.radians(80.0)}


@dataclass
class CollocationResult:
    """A collocation solve of the jump: the finest stage's solution, its stages and its
    interval-wise verification with the exact model."""

    cmj: CMJ
    solution: Solution
    stages: list[dict] = field(default_factory=list)
    intervals: dict | None = None
    label: str = ""

    @property
    def jump_height(self) -> float:
        return -float(self.solution.J) - self.cmj.standing_com_height


def build_collocation_problem(model: Model, smoothing: float = SMOOTHING) -> CMJ:
    """The jump of :func:`.problem.build_problem` on the smoothed twin, t_f <= HORIZON."""
    return build_problem(model, horizon=HORIZON, smoothing=smoothing)


def collocation_method(model: Model, intervals: int, *, verbose: bool = False,
                       max_iter: int = 3000, control_nodes: int | None = None,
                       degree: int | None = None) -> DirectCollocation:
    """Radau IIA (d = 3) on ``intervals`` intervals, linear controls (a value at every mesh
    point, or ``control_nodes`` nodal values: the paper's 21), exact Hessian, the model's
    state boxes, t_f in [0.2, HORIZON] s, the objective scaled by :data:`OBJECTIVE_SCALE`."""
    return DirectCollocation(intervals=intervals, degree=degree or DEGREE,
                             state_bounds=model.state_bounds(),
                             final_time_bounds=(0.2, HORIZON), tol=1e-6, max_iter=max_iter,
                             verbose=verbose, control_nodes=control_nodes,
                             ipopt_options={"obj_scaling_factor": OBJECTIVE_SCALE})


def generic_guess(model: Model, kind: str, *, tf: float = 1.0, level: float = 0.5,
                  samples: int = 41) -> Trajectory:
    """A guess that knows nothing of the jump's solution: ``"rest"`` (standing still, every
    excitation at ``level``) or ``"down-up"`` (the joint angles interpolated from standing to
    :data:`SQUAT` at 0.6 t_f and back, every excitation at ``level``), on [0, tf]
    (:func:`musclesim.model.motion.keyframe_motion`)."""
    if kind not in ("rest", "down-up"):
        raise ValueError(f"generic_guess: kind must be 'rest' or 'down-up', got '{kind}'")
    x0 = model.standing_state()
    knots = {role: [(0.6, angle)] for role, angle in SQUAT.items()} if kind == "down-up" else {}
    return keyframe_motion(model, x0, x0, tf, knots=knots, excitation=level, samples=samples)


def solve_collocation(model: Model, guess: Trajectory | Solution | None, *,
                      meshes: tuple[int, ...] = MESHES, verbose: bool = False,
                      label: str = "", verify: bool = True,
                      control_nodes: int | None = None) -> CollocationResult:
    """Solve the jump on each mesh in turn from ``guess`` (then from the previous mesh's
    solution; the path rows at every Radau point on the finest, :data:`FINAL_PATH_POINTS`),
    and verify the finest interval by interval with the exact model;
    ``control_nodes``: the paper's nodal parameterisation (e.g. 21) instead of a control value
    at every mesh point."""
    cmj = build_collocation_problem(model)
    method = collocation_method(model, meshes[0], verbose=verbose, control_nodes=control_nodes)
    sols = solve_meshes(cmj.problem, method, guess, meshes[:-1], stop_on_failure=False)
    sols.append(solve(cmj.problem, replace(method, intervals=int(meshes[-1]),
                                           path_points=FINAL_PATH_POINTS),
                      sols[-1] if sols else guess))
    stages = []
    for N, sol in zip(meshes, sols, strict=True):
        stages.append({"stage": f"radau-{N}", "intervals": N, "success": bool(sol.success),
                       "message": sol.message, "jump_height_m": -float(sol.J)
                       - cmj.standing_com_height, "tf_s": float(sol.tf),
                       "iterations": int(sol.nit), "wall_time_s": float(sol.wall_time),
                       "build_time_s": float(sol.info["build_time"]),
                       "max_violation": float(sol.max_violation),
                       "active_state_bounds": list(sol.info["active_state_bounds"])})
        log.info("collocation %s N=%d: %.1f cm, lift-off %.3f s, %s", label, N,
                 100 * stages[-1]["jump_height_m"], sol.tf, sol.message)
    sol = sols[-1] if sols else None
    out = CollocationResult(cmj=cmj, solution=sol, stages=stages, label=label)
    if verify and sol is not None:
        out.intervals = verify_collocation(model, sol)
    return out


def confirm_by_multiple_shooting(model: Model, col: CollocationResult, *, nodes: int = 21,
                                 segments: int = 12, steps: int | None = None,
                                 max_iter: int = 600, verbose: bool = False,
                                 paper: CMJ | None = None, stall: int | None = STALL):
    """The second transcription: the paper's parameterisation (``nodes`` nodal excitations,
    free t_f, F_v(t_f) = 0, the exact model, Rosenbrock-W steps) by multiple shooting in
    ``segments`` segments, seeded from the collocation optimum (its excitations sampled at
    the nodes, its states at the segment boundaries), SLSQP on :data:`MS_OBJECTIVE_SCALE` J,
    stopped after ``stall`` iterations without a feasible gain (``max_iter`` a backstop: it
    stops in 11-59 iterations from the seeds measured). Returns (solution, interval
    verification on ~10 sub-intervals per segment, the problem's CMJ). ``paper``: the
    phase-end problem to solve (default: :func:`.problem.build_paper_problem` of the jump,
    t_f in (0.3, HORIZON) s)."""
    from ...ocp.multiple_shooting import MultipleShooting, SegmentedShooting, nodal_guess
    from .problem import DEFAULT_STEPS, build_paper_problem, method

    sol_c = col.solution
    cmj = paper or build_paper_problem(model, tf_bounds=(0.3, HORIZON),
                                       tf_guess=float(sol_c.tf))
    po = method(model, nodes=nodes, steps=steps or DEFAULT_STEPS, max_iter=max_iter,
                verbose=verbose, tol=1e-7)
    ms = SegmentedShooting(cmj.problem, MultipleShooting(
        segments=segments, shooting=po, stall_iterations=stall,
        objective_scale=MS_OBJECTIVE_SCALE))
    traj = sol_c.trajectory
    sol = ms.solve(ms.guess_from(nodal_guess(ms, traj), traj))
    tr = sol.trajectory
    # verified on ~10 sub-intervals per segment (the grid states of each segment, and every
    # segment boundary: there the new segment's start, so the continuity defect is included)
    step = max(1, int(ms.R) // (10 * ms.K))
    b = np.unique(np.concatenate([np.arange(0, ms.R + 1, step), ms.edges]))
    try:
        iv = interval_defects(model, tr.t[b], tr.x[b], sol.controls)
    except RuntimeError as exc:
        iv = {"error": str(exc)}
    return sol, iv, cmj
