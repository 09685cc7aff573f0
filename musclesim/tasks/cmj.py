"""The maximum-height countermovement jump (paper Eqs. 33–35) as an optimal control problem.

Problem (Pandy, Anderson & Hull 1992, 'Optimal Control Problem'):

* dynamics Eqs. 29–30 with excitation dynamics Eq. 32 (or Eq. 31 for the bang-bang comparator),
  from the static standing state;
* maximise the height the COM reaches, J = Y_c(t_f) + Ẏ_c(t_f)²/(2g) (Eq. 33), i.e. minimise −J;
* controls 0 ≤ u ≤ 1 (Eq. 34), w nodal points each plus the free final time t_f (Eq. 24);
* terminal constraint F_v(t_f) = 0: lift-off (Eq. 35), in body weights;
* path constraints during ground contact: F_v ≥ 0 (the ground cannot pull), every joint inside
  the URDF's range (the paper's "no hyperextension", q_knee ≤ 0 and q_hip ≥ 0, are two of the
  range ends) and foot friction |F_h| ≤ μ F_v (:mod:`musclesim.model.limits`).

The dynamics, cost and constraints are written on the model's casadi twin, so the shooting map
is compiled and differentiated exactly; integration is fixed-step Rosenbrock-W (semi-implicit on
the stiff tendon states, :mod:`musclesim.ocp.rosenbrock`).
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..model.model import Model, load_model
from ..ocp import FreeFinalTime, ParameterOptimization, Problem
from ..ocp.rosenbrock import RosenbrockW2
from .liftoff import PATH_EPSILON, VIOLATION_TOL

log = logging.getLogger("musclesim.tasks.cmj")

#: Uniaxial extensors whose activation order the paper reports (proximal to distal).
UNIAXIAL_EXTENSORS = ("GMAX", "VAS", "SOL")


@dataclass(frozen=True)
class CMJ:
    """The jump problem with the pieces that built it (model, standing state, names)."""

    model: Model
    problem: Problem
    x0: np.ndarray
    standing_com_height: float

    @property
    def body_weight(self) -> float:
        return self.model.body_weight


def build_problem(model: Model | None = None, *, tf_bounds: tuple[float, float] = (0.3, 2.0),
                  tf_guess: float = 1.0, validity: bool = True,
                  control_order: tuple[str, ...] | None = None,
                  path_scale: float = 30.0) -> CMJ:
    """Pose the countermovement jump (Eqs. 33–35) on ``model`` (the shipped jumper by default).

    ``control_order`` lists the muscles in the order the problem declares its controls (the
    switching-time parameterisation orders switches by declaration); default: the model's.
    ``validity``: the model's joint ranges and foot friction as path constraints (default;
    :meth:`musclesim.model.limits.ValidityLimits.rows`); off only to study what they change.

    ``path_scale`` multiplies the path-constraint rows (F_v in body weights, angles in rad)
    before they enter the integral form of Eqs. 12–15, whose value is quadratic in the
    violation: unscaled, a 0.9 BW pull for 1 ms adds only 8e-4 BW² s and the SQP merit function
    trades it for height. *Our choice*: 30, so that the same violation counts 0.7.
    """
    import casadi as ca

    model = load_model() if model is None else model
    S = model.symbolic
    x0 = model.standing_state()
    g = model.description.gravity
    bw = model.body_weight

    order = model.muscle_names if control_order is None else tuple(control_order)
    if sorted(order) != sorted(model.muscle_names):
        raise ValueError(f"control_order {order} must be a permutation of {model.muscle_names}")
    perm = [order.index(n) for n in model.muscle_names]  # model control i = problem control perm[i]

    def dynamics(t, x, u):
        return S.rhs(x, ca.vertcat(*[u[j] for j in perm]) if control_order else u)

    def terminal_cost(tf, xf):  # −J of Eq. 33 (m); the rise counts upward velocity only
        pos, vel = S.com(xf)
        return -(pos[1] + ca.fmax(vel[1], 0) ** 2 / (2.0 * g))

    def terminal_equality(tf, xf):  # Eq. 35: F_v(t_f) = 0, in body weights
        return S.grf(xf)[1] / bw

    def path(t, x):  # ≤ 0 during contact
        rows = [-S.grf(x)[1] / bw]
        if validity:  # joint ranges and friction
            rows += model.limits.rows(x[:model.nq], S.grf(x), bw)
        return path_scale * ca.vertcat(*rows)

    com0 = float(model.center_of_mass(x0)[0][1])
    lo, up = tf_bounds
    problem = Problem(
        dynamics=dynamics, x0=x0, state_names=model.state_names,
        control_names=tuple(f"excitation/{n}" for n in order),
        final_time=FreeFinalTime(lower=lo, upper=up, guess=min(max(tf_guess, lo), up)),
        terminal_cost=terminal_cost, terminal_equality=terminal_equality,
        path_state_inequality=path, control_bounds=(np.zeros(model.nu), np.ones(model.nu)),
        backend="casadi", name="countermovement jump")
    return CMJ(model=model, problem=problem, x0=x0, standing_com_height=com0)


def rosenbrock_scheme(model: Model) -> RosenbrockW2:
    """The semi-implicit fixed-step scheme on the model's stiff diagonal.

    The shooting appends integral states (cost, Eqs. 7 and 13) after the model's states; they
    are not stiff and get a zero diagonal.
    """
    import casadi as ca

    S = model.symbolic
    nx = model.nx

    def diagonal(t, x, u):
        d = S.stiff_diagonal(x[:nx], u)
        extra = x.shape[0] - nx
        return ca.vertcat(d, ca.DM.zeros(extra, x.shape[1])) if extra else d

    return RosenbrockW2(diagonal=diagonal)


#: Fixed integration steps over [0, t_f]: 4200 ≈ 0.24 ms at t_f = 1 s, where the Rosenbrock-W
#: scheme's jump-height error against Radau (rtol 1e-10) is ~4 mm on the guess profile
#: (15.8 mm at 0.5 ms, 42 mm at 1 ms; `benchmarks/` prints the study). Coarser grids let the
#: optimiser exploit integration error: a 1000-step optimum "jumped" 38 cm that re-integrates
#: at 4000 steps to a crash through the floor. 4200 is a multiple of 7, 20 and 5 intervals.
DEFAULT_STEPS = 4200


def method(model: Model, *, nodes: int = 21, steps: int = DEFAULT_STEPS,
           gradient: str = "exact", nlp: str = "slsqp", max_iter: int = 300, checkpoint=None,
           resume: bool = False, verbose: bool = True, executor=None, tol: float = 1e-8,
           compile: bool | None = None, scaling: bool = False) -> ParameterOptimization:
    """The paper's method (Fig. 1) with the settings the jump needs.

    ``steps`` fixed Rosenbrock-W steps over [0, t_f]; path constraints in the integral form of
    Eqs. 12–15; ``compile`` (default: when a C compiler is found) JIT-compiles the step.
    ``scaling`` is off: the problem is posed in O(1) units already (u ∈ [0, 1], t_f in s,
    J in m, F_v in body weights), and the generic row scaling by the gradient norm at z0 shrinks
    the very sensitive F_v(t_f) row ~100-fold, which lets SQP ignore lift-off.
    """
    from ..ocp.jit import have_compiler

    if compile is None:
        compile = have_compiler()
    return ParameterOptimization(
        nodes=nodes, steps=steps, scheme=rosenbrock_scheme(model), gradient=gradient, nlp=nlp,
        path_constraints="integral", max_iter=max_iter, checkpoint=checkpoint, resume=resume,
        verbose=verbose, executor=executor, tol=tol, compile=compile, scaling=scaling)


def countermovement_profile(model: Model, *, onset: dict[str, float] | None = None,
                            level: dict[str, float] | None = None, ramp: float = 0.04):
    """A simple coordinated excitation pattern in absolute time (initial guesses).

    Every muscle is off (u = 0) until its onset time, then ramps (over ``ramp`` s) to its level:
    the relaxed start lets the body sink (the countermovement), and the extensors switch on from
    proximal to distal (the order the paper reports). The defaults are *our choice*, picked from a
    coarse grid of onset times and levels (20 cm jump, lift-off at 0.5 s, hip 1° past
    neutral); the optimiser does the rest.
    """
    names = model.muscle_names
    on = {"GMAX": 0.30, "HAMS": 0.30, "VAS": 0.30, "RF": 0.35, "GAS": 0.35, "SOL": 0.35,
          "OPF": 0.35, "TA": 10.0}
    lv = {"GMAX": 1.0, "HAMS": 0.2, "VAS": 1.0, "RF": 0.3, "GAS": 0.8, "SOL": 1.0, "OPF": 1.0,
          "TA": 0.0}
    on.update(onset or {})
    lv.update(level or {})
    t_on = np.array([on.get(n, 10.0) for n in names])
    u_hi = np.array([lv.get(n, 0.0) for n in names])

    def profile(t: float) -> np.ndarray:
        return u_hi * np.clip((t - t_on) / ramp, 0.0, 1.0)

    return profile


def liftoff_guess(model: Model, profile, *, nodes: int = 21, dt: float = 5e-4,
                  t_max: float = 2.0) -> np.ndarray:
    """z0 = [nodal values, t_f] from an absolute-time profile, with t_f at its lift-off.

    The profile is simulated from the standing state until F_v first reaches 0 (Eq. 35); the
    nodes sample it at τ_j t_lo. The guess then (nearly) meets the terminal constraint and
    F_v ≥ 0, which the shooting problem otherwise has to find first.
    """
    from ..errors import MusclesimError
    from ..simulate import simulate

    x0 = model.standing_state()
    traj = simulate(model, x0, profile, t_max, dt=dt)
    if "liftoff" not in traj.events:
        raise MusclesimError(f"the guess profile does not leave the ground within {t_max} s")
    t_lo = traj.events["liftoff"]
    tau = np.linspace(0.0, 1.0, nodes)
    U = np.array([profile(tj * t_lo) for tj in tau])  # (nodes, nu)
    return np.concatenate([U.T.ravel(), [t_lo]])


# --- solving ------------------------------------------------------------------------------------
@dataclass
class CMJResult:
    """What :func:`solve_cmj` found: the solution, its trajectory and how it got there."""

    model: Model
    cmj: CMJ
    solution: object  # musclesim.ocp.Solution
    trajectory: object  # musclesim.results.trajectory.Trajectory, t = 0 .. lift-off
    stages: list[dict]
    starts: list[dict]
    parameterization: str = "linear"
    #: :func:`verify_with_radau` of the solution and the physical-validity audit
    #: (:func:`musclesim.audit.audit`, Radau included) — set by :func:`checked`
    radau: dict | None = None
    audit: object | None = None


def checked(result: CMJResult) -> CMJResult:
    """``result`` with its Radau re-simulation and its physical-validity audit (joint ranges,
    friction, muscles, guards, Radau: :mod:`musclesim.audit`), as every solve returns it."""
    from ..audit import audit

    try:
        radau = verify_with_radau(result)
    except Exception as exc:  # noqa: BLE001 - a failed check is reported (the audit fails it)
        radau = {"error": f"{type(exc).__name__}: {exc}"}
    else:
        radau["within_5mm"] = abs(radau["difference_at_tf_m"]) <= 0.005
    out = copy.copy(result)  # a CMJResult, or any object with its fields
    out.radau, out.audit = radau, audit(result.model, result.trajectory, radau=radau)
    return out


def _to_trajectory(model: Model, sol, order: tuple[str, ...]):
    """The optimiser's trajectory as a results Trajectory in the model's control order."""
    from ..results.trajectory import Trajectory

    tr = sol.trajectory
    idx = [order.index(n) for n in model.muscle_names]
    return Trajectory(np.asarray(tr.t), np.asarray(tr.states)[:, :model.nx],
                      np.asarray(tr.controls)[:, idx], model.state_names, model.control_names,
                      events={"liftoff": float(sol.tf)})


def _stage_record(name: str, nodes: int, steps: int, sol, cmj: CMJ) -> dict:
    return {"stage": name, "nodes": nodes, "steps": steps, "success": bool(sol.success),
            "message": sol.message, "J_m": -float(sol.J),
            "jump_height_m": -float(sol.J) - cmj.standing_com_height, "tf_s": float(sol.tf),
            "iterations": int(sol.nit), "function_evaluations": int(sol.nfev),
            "gradient_evaluations": int(sol.ngev), "wall_time_s": float(sol.wall_time),
            "max_violation": float(sol.max_violation)}


def _perturbed_profile(model: Model, rng: np.random.Generator | None):
    if rng is None:
        return countermovement_profile(model)
    base = {"GMAX": 0.30, "HAMS": 0.30, "VAS": 0.30, "RF": 0.35, "GAS": 0.35, "SOL": 0.35,
            "OPF": 0.35}
    onset = {k: v + rng.uniform(-0.04, 0.04) for k, v in base.items()}
    level = {"HAMS": rng.uniform(0.1, 0.4), "RF": rng.uniform(0.1, 0.5),
             "GAS": rng.uniform(0.5, 1.0)}
    return countermovement_profile(model, onset=onset, level=level)


@dataclass
class JumpSolution:
    """The optimiser's answer in the form the outputs read (like :class:`musclesim.ocp.Solution`).

    ``z`` = [controls, T] of the lift-off formulation (:mod:`musclesim.tasks.liftoff`), ``tf``
    the lift-off time (the final time of Eqs. 33–35), ``J`` = −(Y_c + Ẏ_c²/2g) at lift-off.
    """

    success: bool
    message: str
    z: np.ndarray
    J: float
    tf: float
    horizon: float
    nit: int
    nfev: int
    ngev: int
    wall_time: float
    max_violation: float
    constraints: dict
    kind: str
    nodes: int
    first_on: tuple[bool, ...] = ()

    @property
    def integrations(self) -> int:
        return self.nfev + self.ngev  # each gradient is one reverse sweep per output row

    def controls(self, t):
        """Excitations u(t) (model order): piecewise linear in t (nodal) or bang-bang."""
        arr = np.atleast_1d(np.asarray(t, float))
        nu = len(self.first_on) if self.kind == "switching" else (self.z.size - 1) // self.nodes
        if self.kind == "linear":
            A = self.z[:-1].reshape(nu, self.nodes)
            tn = np.linspace(0.0, self.horizon, self.nodes)
            out = np.array([np.interp(arr, tn, a) for a in A]).T
        else:
            out = np.empty((arr.size, nu))
            for i in range(nu):
                s1, s2 = self.z[2 * i] * self.horizon, self.z[2 * i + 1] * self.horizon
                on = (arr >= s1) & (arr < s2)
                out[:, i] = np.where(on, 0.0, 1.0) if self.first_on[i] else np.where(on, 1.0, 0.0)
        return out[0] if np.ndim(t) == 0 else out


def _jump_solution(r, kind: str, nodes: int, first_on=(),
                   epsilon: float = PATH_EPSILON) -> JumpSolution:
    return JumpSolution(
        success=bool(r.success), message=r.message, z=r.z, J=-r.J, tf=r.liftoff_time,
        horizon=r.horizon, nit=r.nit, nfev=r.nfev, ngev=r.ngev, wall_time=r.wall_time,
        max_violation=max(0.0, r.penalty - epsilon), kind=kind, nodes=nodes,
        first_on=tuple(first_on),
        constraints={"Fv_at_liftoff_bw": 0.0, "path_constraint_integral": r.penalty,
                     "path_constraint_epsilon": epsilon})


def _event_stage(model, cmj, name, z0, *, nodes, steps, iters, verbose, kind="linear",
                 first_on=None, checkpoint=None, resume=False, shooting=None,
                 gradient="exact"):
    from .liftoff import solve_liftoff

    T = float(z0[-1])

    def run(z, suffix=""):
        ck = None if checkpoint is None else f"{checkpoint}.{name}{suffix}.json"
        return solve_liftoff(model, z, nodes=nodes, steps=steps, kind=kind, first_on=first_on,
                             horizon_bounds=(T, T), max_iter=iters, verbose=verbose,
                             checkpoint=ck,
                             resume=resume and ck is not None and Path(ck).exists(),
                             shooting=shooting, gradient=gradient)

    r, sh = run(z0)
    restarted = False
    if np.isfinite(r.J) and r.penalty > PATH_EPSILON + VIOLATION_TOL:
        # ended a little outside the path constraints (SLSQP's iteration limit or line search
        # from an infeasible start): one restart from there, whose fresh quasi-Newton model
        # usually restores feasibility (we saw a 31 cm bang-bang jump at 2.5 epsilon become
        # feasible at 30.9 cm); the restart's counts are added
        r2, sh = run(r.z, "-restart")
        r2.nit, r2.nfev, r2.ngev = r.nit + r2.nit, r.nfev + r2.nfev, r.ngev + r2.ngev
        r2.wall_time += r.wall_time
        r, restarted = r2, True
    sol = _jump_solution(r, kind, nodes, first_on or ())
    rec = {"stage": name, "nodes": nodes if kind == "linear" else 0, "steps": steps,
           "horizon_s": T, "success": sol.success, "message": sol.message, "J_m": r.J,
           "jump_height_m": r.J - cmj.standing_com_height, "tf_s": r.liftoff_time,
           "iterations": r.nit, "function_evaluations": r.nfev, "gradient_evaluations": r.ngev,
           "wall_time_s": r.wall_time, "max_violation": sol.max_violation,
           "gradient": gradient, "restarted": restarted}
    return sol, sh, rec


def _resample(z: np.ndarray, nu: int, nodes_from: int, T_from: float, T_to: float,
              nodes_to: int) -> np.ndarray:
    A = z[:-1].reshape(nu, nodes_from)
    t_from = np.linspace(0.0, T_from, nodes_from)
    t_to = np.linspace(0.0, T_to, nodes_to)
    B = np.array([np.interp(t_to, t_from, a) for a in A])
    return np.concatenate([B.ravel(), [T_to]])


def countermovement_guess(model: Model, nodes: int, horizon: float = 1.0,
                          profile=None) -> np.ndarray:
    """z = [nodal values (muscle after muscle, Eq. 24) of the countermovement excitation
    profile on [0, horizon], horizon]: the lift-off formulation's stage-1 guess."""
    prof = countermovement_profile(model) if profile is None else profile
    A = np.array([prof(t) for t in np.linspace(0.0, horizon, nodes)]).T
    return np.concatenate([A.ravel(), [horizon]])


def _resampled_stage(model, cmj, name, sol, sh, factor, *, nodes, steps, iters, verbose, **ck):
    """A nodal stage from ``sol`` with its nodes spread over [0, factor · t_lo] (the contact
    phase and some room: the horizon bounds the lift-off time from above); returns the better
    of ``sol`` and the new solution, and the stage's record."""
    T = min(2.0, factor * sol.tf)
    z = _resample(sol.z, model.nu, nodes, sol.horizon, T, nodes)
    new, sh_new, rec = _event_stage(model, cmj, name, z, nodes=nodes, steps=steps, iters=iters,
                                    verbose=verbose, shooting=sh, **ck)
    if new.J < sol.J - 1e-9 and new.max_violation <= VIOLATION_TOL:
        return new, sh_new, rec
    return sol, sh, rec


def _solve_event(model, cmj, *, nodes, quick, rng, verbose, steps, max_iter, horizon=1.0,
                 checkpoint=None, resume=False, gradient="exact", switching_seed=False,
                 prebuild_eq31=False):
    prof = _perturbed_profile(model, rng)
    w = min(nodes, 11) if quick else nodes
    n_steps = steps or (2100 if quick else DEFAULT_STEPS)
    z0 = countermovement_guess(model, w, horizon, profile=prof)
    ck = dict(checkpoint=checkpoint, resume=resume, gradient=gradient)
    prebuild = _prebuild_eq31_kernel(model) if prebuild_eq31 and not quick else None
    sol, sh, rec = _event_stage(model, cmj, "event-1", z0, nodes=w, steps=n_steps,
                                iters=max_iter or (400 if quick else 150), verbose=verbose,
                                **ck)
    stages = [rec]
    if not quick and np.isfinite(sol.tf):
        kw = dict(nodes=w, steps=n_steps, iters=max_iter or 400, verbose=verbose, **ck)
        # stage 2: the same number of nodes spread over the contact phase only
        sol, sh, rec = _resampled_stage(model, cmj, "event-2", sol, sh, 1.1, **kw)
        stages.append(rec)
        if prebuild is not None:
            _wait(prebuild)
        if switching_seed:  # optional: a nodal solve seeded by the bang-bang timing search
            sol, sh = _switching_seeded_stage(model, cmj, sol, sh, stages, nodes=w,
                                              steps=n_steps, max_iter=max_iter, verbose=verbose,
                                              **ck)
        # stage 3: over the contact phase of the best solution again (1.15 t_lo of room: the
        # lift-off moves, and the horizon bounds it from above)
        sol, sh, rec = _resampled_stage(model, cmj, "event-3", sol, sh, 1.15, **kw)
        stages.append(rec)
    return sol, sh, stages


def _prebuild_eq31_kernel(model):
    """Compile the Eq. 31 model's native sweeps (the bang-bang comparator's or the optional
    switching-seeded stage's search) in a child process while this one compiles and solves
    the nodal stages: on a fresh cache, or after the user edited the
    model, the two ~10 s compilations then overlap on two cores. Returns the child (or None
    when there is nothing to compile from, or compilation is off); best effort only — if it
    fails, the search compiles the kernel itself."""
    import subprocess
    import sys

    from ..native.compiled import compilation_enabled

    path = Path(str(model.description.file))
    if not compilation_enabled() or not path.is_file():
        return None
    code = ("import sys, musclesim as ms\n"
            "from musclesim.tasks.liftoff import LiftoffShooting\n"
            "m = ms.load_model(sys.argv[1]).with_activation('eq31')\n"
            "LiftoffShooting(m, nodes=2, steps=4)\n")
    try:
        return subprocess.Popen([sys.executable, "-c", code, str(path)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def _wait(proc, timeout: float = 300.0) -> None:
    import subprocess

    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()


def _switching_seeded_stage(model, cmj, sol, sh, stages, *, nodes, steps, max_iter, verbose,
                            checkpoint=None, resume=False, gradient="exact"):
    """Optional stage "event-switching" (``solve_cmj(switching_seed=True)``): a global look at
    the excitation timing, then the nodal solve from it.

    The nodal SLSQP converges to the local optimum nearest its guess (multi-start spreads of
    about a cm). The switching-time problem (two switches per muscle, 16 variables) is cheap to
    scan (200 random patterns) and to optimise, so it explores timing the nodal solve does not:
    the bang-bang comparator's search (Eq. 31 activation, SLSQP from its best three patterns)
    is run from the stage-2 solution and its best solution, sampled at the nodes over
    T = 1.25 t_lo, starts another nodal (Eq. 32) solve; the better is kept. Before the joint
    ranges and friction it raised the shipped jump from 39.8 to 44.3 cm (through the hip
    whip those now exclude); with them it found one feasible pattern (6.7 cm) and an 18.5 cm
    nodal solve (README), hence off by default. The search's runs are reported in the stage's
    record (``seeded_from``).
    """
    m31 = model.with_activation("eq31")
    runs = _switching_runs(m31, build_problem(m31), sol, steps=steps, max_iter=150,
                           verbose=False, checkpoint=checkpoint, resume=resume, n_best=3,
                           tag="switching-seed")
    ok = [r for r in runs if r[0].max_violation <= VIOLATION_TOL and np.isfinite(r[0].J)]
    if not ok:
        return sol, sh
    seed = min(ok, key=lambda r: r[0].J)[0]
    # the horizon bounds the lift-off time from above (no crossing on [0, T]: rejected), and
    # this stage moves lift-off further than stage 2 does: 1.25 t_lo of room (1.1 bound it)
    T3 = min(2.0, 1.25 * float(seed.tf))
    A = seed.controls(np.linspace(0.0, T3, nodes))  # (nodes, nu) bang-bang values
    z3 = np.concatenate([A.T.ravel(), [T3]])
    sol3, sh3, rec3 = _event_stage(model, cmj, "event-switching", z3, nodes=nodes, steps=steps,
                                   iters=max_iter or 400, verbose=verbose, shooting=sh,
                                   checkpoint=checkpoint, resume=resume, gradient=gradient)
    rec3["seeded_from"] = [{k: r[2][k] for k in ("stage", "J_m", "jump_height_m", "tf_s",
                                                 "iterations", "wall_time_s")} for r in runs]
    # the best switching solution itself, so that the bang-bang comparator can start from it
    rec3["seed_switching"] = {"z": seed.z.tolist(), "first_on": list(seed.first_on),
                              "horizon_s": float(seed.horizon), "tf_s": float(seed.tf)}
    stages.append(rec3)
    if sol3.J < sol.J - 1e-9 and sol3.max_violation <= VIOLATION_TOL:
        return sol3, sh3
    return sol, sh


def solve_cmj(model: Model | None = None, *, nodes: int = 21, quick: bool = False,
              bang_bang: bool = False, starts: int = 1, seed: int = 0,
              checkpoint: str | None = None, resume: bool = False, verbose: bool = True,
              executor=None, max_iter: int | None = None, steps: int | None = None,
              formulation: str = "event", gradient: str = "exact",
              switching_seed: bool = False) -> CMJResult:
    """Solve the maximum-height countermovement jump (Eqs. 33–35) by parameter optimisation.

    ``formulation="event"`` (default, :mod:`musclesim.tasks.liftoff`): w nodal values per muscle
    (Eq. 23) on a horizon T, the final time being the lift-off event F_v = 0 (Eq. 35) found on
    the fixed grid; maximise Eq. 33 there with SLSQP and exact gradients, joint ranges and
    friction as an integral constraint (Eqs. 12–15), in three stages (T = 1 s, ≤ 150
    iterations; T = 1.1 t_lo with the nodes resampled over the contact phase, ≤ 400 iterations;
    the nodes resampled over 1.15 t_lo of the best so far). ``switching_seed`` adds, before the
    last stage, a nodal solve seeded by the best switching-time solution
    (:func:`_switching_seeded_stage`); under the joint ranges and friction its search finds
    almost no feasible bang-bang pattern and it did not improve the shipped jump (README), so
    it is off by default.
    ``quick``: one stage, 11 nodes, 2100 steps, up to 400 iterations. ``formulation="paper"``: the
    literal free-t_f problem through :func:`musclesim.ocp.solve` (:func:`solve_cmj_paper`).

    ``bang_bang`` solves the Eq. 31 comparator (two switching times per muscle, started from
    the nodal solution's switches). ``starts`` > 1 repeats the solve from perturbed initial
    guesses (through ``executor`` when given) and keeps the best; every start's J is reported.
    ``checkpoint`` (a path prefix) keeps every stage's evaluations; ``resume`` replays them.
    ``gradient``: "exact" (reverse sweep, default) or "fd" (the paper's forward differences,
    batched on SIMD lanes) for the event formulation.
    """
    t_start = time.perf_counter()
    model = load_model() if model is None else model
    cmj = build_problem(model)
    if formulation == "paper":
        return solve_cmj_paper(model, nodes=nodes, quick=quick, checkpoint=checkpoint,
                               resume=resume, verbose=verbose, max_iter=max_iter, steps=steps)
    kw = dict(nodes=nodes, quick=quick, verbose=verbose, steps=steps, max_iter=max_iter,
              gradient=gradient, switching_seed=switching_seed)
    rngs = [None] + [np.random.default_rng(seed + k) for k in range(1, starts)]
    if starts > 1 and executor is not None:
        futures = [executor.submit(_event_worker, str(model.description.file), k, seed,
                                   {**kw, "verbose": False}) for k in range(starts)]
        runs = [f.result() for f in futures]
    else:
        runs = []
        for k, rng in enumerate(rngs):
            ck = None if checkpoint is None else f"{checkpoint}.start{k}"
            sol_k, sh_k, st_k = _solve_event(model, cmj, rng=rng, checkpoint=ck,
                                             resume=resume, **kw, prebuild_eq31=k == 0 and (
                                                 bang_bang or switching_seed))
            runs.append({"z": sol_k.z, "stages": st_k, "sol": sol_k, "sh": sh_k})
    records = []
    for k, r in enumerate(runs):
        def feasible(st):
            return st["max_violation"] <= VIOLATION_TOL

        last = r["stages"][-1] if feasible(r["stages"][-1]) else r["stages"][0]
        best_st = max(r["stages"], key=lambda s: s["J_m"] if feasible(s) else -9)
        records.append({"start": k, "J_m": best_st["J_m"],
                        "jump_height_m": best_st["jump_height_m"], "tf_s": best_st["tf_s"],
                        "feasible": feasible(best_st), "stages": r["stages"],
                        "last": last["stage"]})
    k_best = max(range(len(runs)), key=lambda k: records[k]["J_m"]
                 if records[k]["feasible"] else -9)
    best = runs[k_best]
    if "sol" not in best:  # from a worker: rebuild its kept solution by one evaluation at z
        from .liftoff import LiftoffResult, LiftoffShooting

        z = np.asarray(best["z"], float)
        kept = max((st for st in best["stages"] if st["max_violation"] <= VIOLATION_TOL),
                   key=lambda st: st["J_m"], default=best["stages"][0])
        nodes_b = (len(z) - 1) // model.nu
        sh = LiftoffShooting(model, nodes=nodes_b, steps=int(kept["steps"]))
        J, P, t_lo, _ = sh.evaluate(z)
        sol = _jump_solution(LiftoffResult(
            z=z, horizon=float(z[-1]), nodes=nodes_b, J=J, liftoff_time=t_lo, penalty=P,
            success=bool(kept["success"]), message=kept["message"],
            nit=int(kept["iterations"]), nfev=int(kept["function_evaluations"]),
            ngev=int(kept["gradient_evaluations"]),
            wall_time=float(sum(st["wall_time_s"] for st in best["stages"]))), "linear", nodes_b)
        best = {**best, "sol": sol, "sh": sh}
    sol, sh, stages = best["sol"], best["sh"], best["stages"]
    # counts of the whole solve (all stages), not of its last stage only; the wall time of this
    # call (compilation, any seed search and all starts included)
    sol = replace(sol, nit=sum(int(st["iterations"]) for st in stages),
                  nfev=sum(int(st["function_evaluations"]) for st in stages),
                  ngev=sum(int(st["gradient_evaluations"]) for st in stages),
                  wall_time=time.perf_counter() - t_start)
    from .liftoff import liftoff_trajectory

    traj = liftoff_trajectory(model, sh, sol.z)
    result = CMJResult(model=model, cmj=cmj, solution=sol, trajectory=traj, stages=stages,
                       starts=records if starts > 1 else [], parameterization="linear")
    if bang_bang:
        return solve_bang_bang_event(model, result, verbose=verbose, steps=steps,
                                     checkpoint=checkpoint, resume=resume)
    return checked(result)


def _event_worker(model_file: str, k: int, seed: int, kw: dict) -> dict:
    """One multi-start run in a worker process (picklable in and out)."""
    model = load_model(model_file)
    cmj = build_problem(model)
    rng = None if k == 0 else np.random.default_rng(seed + k)
    sol, _, stages = _solve_event(model, cmj, rng=rng, **kw)
    return {"z": sol.z.tolist(), "stages": stages}


def _seed_merit(J: float, P: float) -> float:
    """A seed's rank: J (m) less its path-constraint excess over ε (1 m per unit of the scaled
    integral; *our choice*: a 1 ms, 0.1 BW friction excess at lift-off costs ~1 cm)."""
    return J - max(0.0, P - PATH_EPSILON)


def _switching_runs(model: Model, cmj: CMJ, sol, *, steps: int | None, max_iter: int,
                    verbose: bool, checkpoint: str | None, resume: bool, n_best: int = 3,
                    tag: str = "bang-bang") -> list:
    """SLSQP runs of the switching-time problem (two switches per muscle) on ``model``, from
    the best ``n_best`` of: the switches of the nodal solution ``sol`` (excitation crossing
    0.5), variants with the biarticulars/TA left off, and 200 seeded random switch patterns; on
    a horizon of 1.3 × the nodal lift-off time. Returns the ``_event_stage`` triples."""
    import itertools

    from .liftoff import LiftoffShooting

    T = min(2.0, 1.3 * float(sol.tf))  # room past the nodal lift-off: t_lo < T, not at T
    tau = np.linspace(0.0, 1.0, 801)
    U = sol.controls(tau * T)
    sw, first_on = [], []
    for i in range(model.nu):
        on = U[:, i] > 0.5
        first_on.append(bool(on[0]))
        change = np.flatnonzero(on[1:] != on[:-1])
        s1 = tau[change[0] + 1] if len(change) else 1.0
        s2 = tau[change[1] + 1] if len(change) > 1 else 1.0
        sw.append([s1, max(s1, s2)])
    n_steps = steps or DEFAULT_STEPS
    # Thresholding turns the nodal solution's partial excitations of the biarticular muscles and
    # TA into full ones, which can collapse the jump; try each of them left off (the whole
    # horizon inside [s1, s2] when it starts on, an empty interval when it starts off) and keep
    # the best-jumping candidate as the start of the optimisation (one compiled shooting).
    sh0 = LiftoffShooting(model, nodes=0, steps=n_steps, kind="switching",
                          first_on=tuple(first_on))
    names = model.muscle_names
    optional = [n for n in ("GAS", "RF", "HAMS", "TA") if n in names]
    seeds: list[tuple[float, np.ndarray]] = []
    for mask in itertools.product((False, True), repeat=len(optional)):
        zc = [list(v) for v in sw]
        for off, n in zip(mask, optional, strict=True):
            if off:
                i = names.index(n)
                zc[i] = [0.0, 1.0] if first_on[i] else [1.0, 1.0]
        z_c = np.array([v for pair in zc for v in pair] + [T])
        J, P, _, _ = sh0.evaluate(z_c)
        if np.isfinite(J):
            seeds.append((_seed_merit(J, P), z_c))
    # ... and a seeded random search over onsets and durations (200 candidates, ~20 ms each):
    # the thresholded nodal switches alone often start the bang-bang solve from a collapse.
    rng = np.random.default_rng(0)
    for _ in range(200):
        on = rng.uniform(0.3, 0.85, model.nu)
        zc = np.column_stack([on, np.minimum(on + rng.uniform(0.05, 1.0, model.nu), 1.0)])
        for i in range(model.nu):
            if first_on[i]:  # on at the start: switch off early, maybe on again late
                zc[i] = [rng.uniform(0.0, 0.4), rng.uniform(0.5, 1.0)]
        z_c = np.concatenate([zc.ravel(), [T]])
        J, P, _, _ = sh0.evaluate(z_c)
        if np.isfinite(J):
            seeds.append((_seed_merit(J, P), z_c))
    # SLSQP from the three best seeds by merit (a single start can slide into a collapse whose
    # F_v = 0 'lift-off' is a flat local optimum); keep the best result. Under the joint ranges
    # and friction almost no bang-bang pattern is feasible as it is (we saw 9 of 200 random
    # ones, none above 10 cm, and the thresholded nodal optimum 40 times over the bound), so
    # infeasible seeds compete too and SLSQP restores feasibility from them.
    seeds.sort(key=lambda c: -c[0])
    starts = [c[1] for c in seeds[:n_best]] or [np.array([v for pair in sw for v in pair] + [T])]
    runs = []
    for k, z0 in enumerate(starts):
        ck = None if checkpoint is None else f"{checkpoint}.{tag}{k}"
        runs.append(_event_stage(model, cmj, f"{tag}-{k}", z0, nodes=0, steps=n_steps,
                                 iters=max_iter, verbose=verbose, kind="switching",
                                 first_on=tuple(first_on), checkpoint=ck, resume=resume,
                                 shooting=sh0))
    return runs


def solve_bang_bang_event(model: Model, nodal: CMJResult, *, verbose: bool = True,
                          steps: int | None = None, max_iter: int = 150,
                          checkpoint: str | None = None, resume: bool = False) -> CMJResult:
    """The Eq. 31 comparator: bang-bang excitations, two switching times per muscle.

    Started from the best of: the nodal (Eq. 32) solution's switches (excitation crossing 0.5),
    variants with the biarticulars/TA left off, and 200 seeded random switch patterns (SLSQP
    from the best three), and from the switching solution that seeded the optional
    switching-seeded nodal stage, if it ran; the
    best result that a Radau re-simulation confirms within 5 mm is kept. Each search runs on a
    horizon of 1.3 × its seed's lift-off time, in the lift-off formulation with the
    step-averaged bang-bang control.
    """
    from .liftoff import liftoff_trajectory

    model31 = model.with_activation("eq31")
    cmj31 = build_problem(model31)
    runs = _switching_runs(model31, cmj31, nodal.solution, steps=steps, max_iter=max_iter,
                           verbose=verbose, checkpoint=checkpoint, resume=resume)
    seed = next((st["seed_switching"] for st in nodal.stages if "seed_switching" in st), None)
    if seed is not None:  # also from the switching solution that seeded that stage (as it
        # is: re-thresholding its excitations on a grid moves the switches by ~1 ms, which we
        # saw turn its 42 cm jump into an early 'lift-off' during the countermovement)
        from .liftoff import LiftoffShooting

        first_on = tuple(bool(v) for v in seed["first_on"])
        n_steps = steps or DEFAULT_STEPS
        sh_seed = LiftoffShooting(model31, nodes=0, steps=n_steps, kind="switching",
                                  first_on=first_on)
        ck = None if checkpoint is None else f"{checkpoint}.bang-bang-seed"
        runs.append(_event_stage(model31, cmj31, "bang-bang-seed", np.asarray(seed["z"], float),
                                 nodes=0, steps=n_steps, iters=max_iter, verbose=verbose,
                                 kind="switching", first_on=first_on, checkpoint=ck,
                                 resume=resume, shooting=sh_seed))
    # Keep the best result whose jump an independent Radau integration of the same (truly
    # discontinuous) excitations confirms within 5 mm: a bang-bang optimum can sit where the
    # fixed-step scheme is inaccurate (we saw a 46 cm countermovement with 5 BW peaks that Radau
    # turned into a crash).
    results = []
    for sol_k, sh_k, rec_k in runs:
        if sol_k.max_violation > VIOLATION_TOL or not np.isfinite(sol_k.J):
            continue
        res_k = checked(CMJResult(model=model31, cmj=cmj31, solution=sol_k,
                                  trajectory=liftoff_trajectory(model31, sh_k, sol_k.z),
                                  stages=[r[2] for r in runs], starts=[],
                                  parameterization="switching"))
        rec_k["radau_difference_m"] = res_k.radau.get("difference_at_tf_m")
        rec_k["audit_passed"] = res_k.audit.passed
        results.append((res_k.audit.passed, sol_k.J, res_k))
    if not results:
        sol31, sh, _ = min(runs, key=lambda r: r[0].J)
        return checked(CMJResult(model=model31, cmj=cmj31, solution=sol31,
                                 trajectory=liftoff_trajectory(model31, sh, sol31.z),
                                 stages=[r[2] for r in runs], starts=[],
                                 parameterization="switching"))
    validated = [r for r in results if r[0]]
    best = min(validated or results, key=lambda r: r[1])
    if not validated:
        log.warning("no bang-bang result passes its audit (Radau within 5 mm included); "
                    "reporting the best")
    return best[2]


def solve_cmj_paper(model: Model, *, nodes: int = 21, quick: bool = False, checkpoint=None,
                    resume: bool = False, verbose: bool = True, max_iter: int | None = None,
                    steps: int | None = None, z0: np.ndarray | None = None) -> CMJResult:
    """The literal formulation: free t_f, F_v(t_f) = 0, F_v ≥ 0, joint ranges and friction as
    integral path constraints, solved by :func:`musclesim.ocp.solve` (SLSQP, exact gradients)
    from the lift-off-consistent guess. Kept for comparison: from this guess SLSQP tends to move
    t_f past the first lift-off (see :mod:`musclesim.tasks.liftoff`)."""
    from ..ocp import solve

    cmj = build_problem(model)
    w = min(nodes, 11) if quick else nodes
    z = liftoff_guess(model, countermovement_profile(model), nodes=w) if z0 is None else z0
    meth = method(model, nodes=w, steps=steps or (2100 if quick else DEFAULT_STEPS),
                  max_iter=max_iter or (40 if quick else 300), checkpoint=checkpoint,
                  resume=resume, verbose=verbose)
    sol = solve(cmj.problem, meth, z0=z)
    rec = _stage_record("paper", w, meth.steps, sol, cmj)
    traj = _to_trajectory(model, sol, model.muscle_names)
    return checked(CMJResult(model=model, cmj=cmj, solution=sol, trajectory=traj,
                             stages=[rec], starts=[], parameterization="linear"))


def verify_with_radau(result: CMJResult, *, rtol: float = 1e-9, atol: float = 1e-9) -> dict:
    """Re-simulate the optimal excitations with scipy's Radau (stiff, adaptive, tight tolerances).

    The acceptance check of the jump: the same controls u(t) (piecewise linear or bang-bang)
    integrated by an independent stiff integrator with the casadi Jacobian, to the optimiser's
    lift-off time and on to Radau's own first F_v = 0 crossing. Returns both jump heights
    (Eq. 33 at lift-off, relative to standing), F_v there and the smallest F_v before.
    """
    import casadi as ca
    from scipy.integrate import solve_ivp

    model, sol = result.model, result.solution
    S = model.symbolic
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    jac = ca.Function("rhs_jacobian", [x, u], [ca.jacobian(S.rhs(x, u), x)])
    tf = float(sol.tf)
    bw = model.body_weight
    g = model.description.gravity

    def f(t, y):
        return np.asarray(S.rhs(y, sol.controls(t))).ravel()

    def J(t, y):
        return np.asarray(jac(y, sol.controls(t)))

    def fv(t, y):
        return float(S.grf(y)[1]) / bw

    fv.terminal, fv.direction = True, -1
    x0 = model.standing_state()
    out = solve_ivp(f, (0.0, min(2.0, 1.2 * tf)), x0, method="Radau", jac=J, rtol=rtol,
                    atol=atol, dense_output=True, max_step=tf / 400, events=fv)

    def height(xx):
        pos, vel = (np.asarray(v).ravel() for v in S.com(xx))
        return float(pos[1] + vel[1] ** 2 / (2 * g)) - result.cmj.standing_com_height

    t_lo = float(out.t_events[0][0]) if len(out.t_events[0]) else float("nan")
    ts = np.linspace(0.0, tf, 801)
    fvs = np.array([fv(t, out.sol(t)) for t in ts])
    h_opt = height(result.trajectory.x[-1])
    return {"radau_success": bool(out.success), "radau_nfev": int(out.nfev), "rtol": rtol,
            "jump_height_optimizer_m": h_opt,
            "jump_height_radau_at_tf_m": height(out.sol(tf)),
            "jump_height_radau_at_own_liftoff_m": height(out.sol(t_lo)) if t_lo == t_lo
            else float("nan"),
            "difference_at_tf_m": height(out.sol(tf)) - h_opt,
            "liftoff_time_optimizer_s": tf, "liftoff_time_radau_s": t_lo,
            "Fv_at_tf_radau_bw": fv(tf, out.sol(tf)), "Fv_min_before_tf_radau_bw":
            float(fvs[:-1].min())}
