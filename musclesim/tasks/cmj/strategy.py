"""How the countermovement jump is solved: stages, resampling, multi-start and the bang-bang
comparator, every solve through the front door ``musclesim.ocp.solve(problem, method)``.

Stages (:func:`solve_cmj`): the nodal problem (:mod:`.problem`) on T = 1 s (≤ 150 SLSQP
iterations); the nodes resampled over the contact phase, T = 1.1 t_lo (≤ 400); resampled again
over 1.15 t_lo of the best so far. A stage that ends outside the path constraints is restarted
once from where it stopped (a fresh quasi-Newton model usually restores feasibility). A later
stage replaces the best so far when :func:`better`: a feasible stage always beats an
infeasible one, however high the infeasible one jumped. ``starts`` > 1 repeats this from perturbed
guesses and keeps the best; the bang-bang comparator (Eq. 31) is the same problem with one
pulse per muscle (``parameterization="pulse"``).
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ...model.model import Model, load_model
from ...ocp import continuation, solution_at, solve
from ...ocp import evaluate as evaluate_points
from .problem import (
    CMJ,
    DEFAULT_STEPS,
    PATH_EPSILON,
    VIOLATION_TOL,
    build_paper_problem,
    build_problem,
    countermovement_guess,
    countermovement_profile,
    liftoff_guess,
    method,
)

log = logging.getLogger("musclesim.tasks.cmj")

#: Uniaxial extensors whose activation order the paper reports (proximal to distal).
UNIAXIAL_EXTENSORS = ("GMAX", "VAS", "SOL")


# --- solving ------------------------------------------------------------------------------------
@dataclass
class CMJResult:
    """What :func:`solve_cmj` found: the solution, its trajectory and how it got there."""

    model: Model
    cmj: CMJ
    solution: object  # musclesim.ocp.Solution
    trajectory: object  # musclesim.trajectory.Trajectory, t = 0 .. lift-off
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
    from ...audit import audit

    try:
        radau = verify_with_radau(result)
    except Exception as exc:  # noqa: BLE001 - a failed check is reported (the audit fails it)
        radau = {"error": f"{type(exc).__name__}: {exc}"}
    else:
        radau["within_5mm"] = abs(radau["difference_at_tf_m"]) <= 0.005
    out = copy.copy(result)  # a CMJResult, or any object with its fields
    out.radau, out.audit = radau, audit(result.model, result.trajectory, radau=radau)
    return out


def penalty(sol) -> float:
    """The path-constraint integral (Eqs. 12–15) of a jump solution."""
    return float(sol.constraints["path"][0]) + PATH_EPSILON


def feasible(sol) -> bool:
    """Whether a jump solution meets its path and terminal constraints within
    :data:`VIOLATION_TOL` (:func:`musclesim.ocp.continuation.feasible`: the terminal rows
    count too; the path integral alone let a quick stage that SLSQP left with
    |F_h(t_f)| = 0.047 BW count as feasible: it was neither restarted nor rejected)."""
    return continuation.feasible(sol, VIOLATION_TOL)


def _gradient(name: str):
    from ...ocp import Adjoint, ForwardDifferences

    if name not in ("exact", "fd"):
        raise ValueError(f"gradient must be 'exact' or 'fd', got '{name}'")
    if name == "exact":
        return Adjoint()
    from ...native.lanes import machine_lanes

    return ForwardDifferences(lanes=machine_lanes())  # 8 with AVX-512, 4 with AVX2


def _stage(cmj: CMJ, name: str, z0: np.ndarray, *, nodes: int, steps: int, iters: int,
           verbose: bool, parameterization: str = "linear", first_level="lower",
           checkpoint: str | None = None, resume: bool = False, gradient: str = "exact"):
    """One SLSQP solve of the jump on the horizon z0[-1] (+ one restart when it ends outside
    its constraints, :func:`feasible`); returns (solution, record)."""
    T = float(z0[-1])
    problem = cmj.with_horizon(T).problem
    engine = None if gradient == "exact" else "compiled"

    def run(z, suffix=""):
        ck = None if checkpoint is None else f"{checkpoint}.{name}{suffix}.json"
        meth = method(cmj.model, nodes=max(nodes, 2), steps=steps, max_iter=iters,
                      gradient=_gradient(gradient), parameterization=parameterization,
                      first_level=first_level, verbose=verbose, checkpoint=ck,
                      resume=resume and ck is not None and Path(ck).exists(), engine=engine)
        return solve(problem, meth, z0=z)

    sol = run(z0)
    restarted = False
    if np.isfinite(sol.J) and not feasible(sol):
        # (we saw a 31 cm bang-bang jump at 2.5 ε become feasible at 30.9 cm)
        again = run(sol.z, "-restart")
        sol = replace(again, nit=sol.nit + again.nit, nfev=sol.nfev + again.nfev,
                      ngev=sol.ngev + again.ngev, wall_time=sol.wall_time + again.wall_time)
        restarted = True
    rec = _stage_record(name, sol, cmj, nodes if parameterization == "linear" else 0, steps,
                        horizon_s=T, gradient=gradient, restarted=restarted)
    return sol, rec


def _stage_record(name: str, sol, cmj: CMJ, nodes: int, steps: int, **extra) -> dict:
    """One stage's outcome as the summary and the multi-start records store it."""
    return {"stage": name, "nodes": nodes, "steps": steps, "success": bool(sol.success),
            "message": sol.message, "J_m": -float(sol.J),
            "jump_height_m": -float(sol.J) - cmj.standing_com_height, "tf_s": float(sol.tf),
            "iterations": int(sol.nit), "function_evaluations": int(sol.nfev),
            "gradient_evaluations": int(sol.ngev), "wall_time_s": float(sol.wall_time),
            "max_violation": float(sol.max_violation), **extra}


def _perturbed_profile(model: Model, rng: np.random.Generator | None):
    if rng is None:
        return countermovement_profile(model)
    base = {"GMAX": 0.30, "HAMS": 0.30, "VAS": 0.30, "RF": 0.35, "GAS": 0.35, "SOL": 0.35,
            "OPF": 0.35}
    onset = {k: v + rng.uniform(-0.04, 0.04) for k, v in base.items()}
    level = {"HAMS": rng.uniform(0.1, 0.4), "RF": rng.uniform(0.1, 0.5),
             "GAS": rng.uniform(0.5, 1.0)}
    return countermovement_profile(model, onset=onset, level=level)


def _resampled_stage(cmj, name, sol, factor, *, nodes, **kw):
    """A nodal stage from ``sol`` with its nodes spread over [0, factor · t_lo] (the horizon
    bounds the lift-off time from above); the better of ``sol`` and the new one, and the
    stage's record."""
    T = min(2.0, factor * sol.tf)
    z = continuation.resample_nodes(sol.z, cmj.model.nu, nodes, float(sol.z[-1]), T, nodes)
    new, rec = _stage(cmj, name, z, nodes=nodes, **kw)
    return (new if better(new, sol) else sol), rec


def better(a, b) -> bool:
    """Whether jump solution ``a`` is kept over ``b`` (:func:`musclesim.ocp.continuation.better`
    at :data:`VIOLATION_TOL`): a feasible one over an infeasible one whatever their heights."""
    return continuation.better(a, b, VIOLATION_TOL)


def solve_staged(cmj: CMJ, z0: np.ndarray | None = None, *, nodes: int = 21,
                 quick: bool = False, rng: np.random.Generator | None = None,
                 verbose: bool = True, steps: int | None = None, max_iter: int | None = None,
                 horizon: float = 1.0, checkpoint: str | None = None, resume: bool = False,
                 gradient: str = "exact"):
    """The staged nodal solve of a jump problem (module docstring) from z0 = [nodal values,
    T] (default: the countermovement guess, perturbed by ``rng``); returns (solution, stage
    records). Any jump posed like :func:`.problem.build_problem` (e.g. a squat jump) can use
    it."""
    model = cmj.model
    w = min(nodes, 11) if quick else nodes
    n_steps = steps or (2100 if quick else DEFAULT_STEPS)
    if z0 is None:
        z0 = countermovement_guess(model, w, horizon, profile=_perturbed_profile(model, rng))
    else:
        w = (len(z0) - 1) // model.nu
    ck = dict(checkpoint=checkpoint, resume=resume, gradient=gradient, verbose=verbose,
              steps=n_steps)
    sol, rec = _stage(cmj, "event-1", z0, nodes=w, iters=max_iter or (400 if quick else 150),
                      **ck)
    stages = [rec]
    if not quick and np.isfinite(sol.tf):
        kw = dict(nodes=w, iters=max_iter or 400, **ck)
        sol, rec = _resampled_stage(cmj, "event-2", sol, 1.1, **kw)
        stages.append(rec)
        sol, rec = _resampled_stage(cmj, "event-3", sol, 1.15, **kw)
        stages.append(rec)
    return sol, stages


def solve_cmj(model: Model | None = None, *, nodes: int = 21, quick: bool = False,
              bang_bang: bool = False, starts: int = 1, seed: int = 0,
              checkpoint: str | None = None, resume: bool = False, verbose: bool = True,
              executor=None, max_iter: int | None = None, steps: int | None = None,
              formulation: str = "event", gradient: str = "exact") -> CMJResult:
    """Solve the maximum-height countermovement jump (Eqs. 33–35) by parameter optimisation.

    ``formulation="event"`` (default): the stages of the module docstring on the lift-off
    event problem (:func:`.problem.build_problem`), exact gradients by reverse sweeps
    (``gradient="exact"``) or the paper's forward differences on SIMD lanes (``"fd"``).
    ``quick``: one stage, 11 nodes, 2100 steps, up to 400 iterations. ``formulation="paper"``:
    the literal free-t_f problem (:func:`solve_cmj_paper`). ``bang_bang`` adds the Eq. 31
    comparator (:func:`solve_bang_bang_event`). ``starts`` > 1 repeats the solve from perturbed
    guesses (through ``executor`` when given) and keeps the best; every start's J is reported.
    ``checkpoint`` (a path prefix) keeps every stage's evaluations; ``resume`` replays them.
    """
    t_start = time.perf_counter()
    model = load_model() if model is None else model
    if formulation == "paper":
        return solve_cmj_paper(model, nodes=nodes, quick=quick, checkpoint=checkpoint,
                               resume=resume, verbose=verbose, max_iter=max_iter, steps=steps)
    cmj = build_problem(model)
    kw = dict(nodes=nodes, quick=quick, verbose=verbose, steps=steps, max_iter=max_iter,
              gradient=gradient)
    if starts > 1 and executor is not None:
        runs = continuation.map_starts(_worker, [(str(model.description.file), k, seed,
                                                  {**kw, "verbose": False})
                                                 for k in range(starts)], executor)
    else:
        def one(k):
            rng = None if k == 0 else np.random.default_rng(seed + k)
            ck = None if checkpoint is None else f"{checkpoint}.start{k}"
            sol_k, st_k = solve_staged(cmj, rng=rng, checkpoint=ck, resume=resume, **kw)
            return {"z": sol_k.z, "stages": st_k, "sol": sol_k}

        runs = continuation.map_starts(one, [(k,) for k in range(starts)])
    records = [_start_record(k, r["stages"]) for k, r in enumerate(runs)]
    k_best = max(range(len(runs)), key=lambda k: records[k]["J_m"]
                 if records[k]["feasible"] else -9)
    best = runs[k_best]
    sol = best.get("sol")
    if sol is None:  # from a worker: the kept solution rebuilt by one evaluation at its z
        z = np.asarray(best["z"], float)
        kept = max((st for st in best["stages"] if st["max_violation"] <= VIOLATION_TOL),
                   key=lambda st: st["J_m"], default=best["stages"][0])
        w = (len(z) - 1) // model.nu
        sol = solution_at(cmj.with_horizon(float(z[-1])).problem,
                          method(model, nodes=w, steps=int(kept["steps"]), verbose=False), z,
                          message=kept["message"])
    stages = best["stages"]
    # counts of the whole solve (all stages); the wall time of this call
    sol = replace(sol, nit=sum(int(st["iterations"]) for st in stages),
                  nfev=sum(int(st["function_evaluations"]) for st in stages),
                  ngev=sum(int(st["gradient_evaluations"]) for st in stages),
                  wall_time=time.perf_counter() - t_start)
    result = CMJResult(model=model, cmj=cmj, solution=sol, trajectory=sol.trajectory,
                       stages=stages, starts=records if starts > 1 else [],
                       parameterization="linear")
    if bang_bang:
        return solve_bang_bang_event(model, result, verbose=verbose, steps=steps,
                                     checkpoint=checkpoint, resume=resume)
    return checked(result)


def _start_record(k: int, stages: list[dict]) -> dict:
    def ok(st):
        return st["max_violation"] <= VIOLATION_TOL

    last = stages[-1] if ok(stages[-1]) else stages[0]
    best = max(stages, key=lambda s: s["J_m"] if ok(s) else -9)
    return {"start": k, "J_m": best["J_m"], "jump_height_m": best["jump_height_m"],
            "tf_s": best["tf_s"], "feasible": ok(best), "stages": stages,
            "last": last["stage"]}


def _worker(model_file: str, k: int, seed: int, kw: dict) -> dict:
    """One multi-start run in a worker process (picklable in and out)."""
    cmj = build_problem(load_model(model_file))
    rng = None if k == 0 else np.random.default_rng(seed + k)
    sol, stages = solve_staged(cmj, rng=rng, **kw)
    return {"z": sol.z.tolist(), "stages": stages}


def _seed_merit(J: float, P: float) -> float:
    """A seed's rank: J (m) less its path-constraint excess over ε (1 m per unit of the scaled
    integral; *our choice*: a 1 ms, 0.1 BW friction excess at lift-off costs ~1 cm)."""
    return J - max(0.0, P - PATH_EPSILON)


def _pulse_seeds(cmj31: CMJ, sol, T: float, steps: int) -> tuple[list, dict]:
    """Candidate pulse patterns (z = [on, off per muscle, T], in τ = t / T) ranked by merit:
    the nodal solution's excitations thresholded at 0.5, variants with the biarticulars/TA
    left off, and 200 seeded random patterns; and the first levels they share."""
    import itertools

    model = cmj31.model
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
    names = model.muscle_names
    cands = []
    # thresholding turns the nodal solution's partial excitations of the biarticulars and TA
    # into full ones, which can collapse the jump: each of them also left off
    optional = [n for n in ("GAS", "RF", "HAMS", "TA") if n in names]
    for mask in itertools.product((False, True), repeat=len(optional)):
        zc = [list(v) for v in sw]
        for off, n in zip(mask, optional, strict=True):
            if off:
                i = names.index(n)
                zc[i] = [0.0, 1.0] if first_on[i] else [1.0, 1.0]
        cands.append(np.array([v for pair in zc for v in pair] + [T]))
    rng = np.random.default_rng(0)
    for _ in range(200):  # the thresholded switches alone often start from a collapse
        on = rng.uniform(0.3, 0.85, model.nu)
        zc = np.column_stack([on, np.minimum(on + rng.uniform(0.05, 1.0, model.nu), 1.0)])
        for i in range(model.nu):
            if first_on[i]:  # on at the start: switch off early, maybe on again late
                zc[i] = [rng.uniform(0.0, 0.4), rng.uniform(0.5, 1.0)]
        cands.append(np.concatenate([zc.ravel(), [T]]))
    levels = {c: ("upper" if f else "lower") for c, f in zip(model.control_names, first_on,
                                                             strict=True)}
    meth = method(model, steps=steps, parameterization="pulse", first_level=levels,
                  verbose=False)
    out = evaluate_points(cmj31.with_horizon(T).problem, meth, np.array(cands))
    ranked = [(_seed_merit(-J, c[-1] + PATH_EPSILON), z) for J, c, z, ok in
              zip(out["J"], out["c"], cands, out["ok"], strict=True) if ok]
    ranked.sort(key=lambda r: -r[0])
    return ranked, levels


def solve_bang_bang_event(model: Model, nodal: CMJResult, *, verbose: bool = True,
                          steps: int | None = None, max_iter: int = 150,
                          checkpoint: str | None = None, resume: bool = False,
                          n_best: int = 3) -> CMJResult:
    """The Eq. 31 comparator: bang-bang excitations, one pulse (two switching times) per
    muscle, on a horizon of 1.3 × the nodal lift-off time. SLSQP from the best ``n_best``
    candidate patterns (:func:`_pulse_seeds`; under the joint ranges and friction almost none is
    feasible as it is, so infeasible seeds compete too); the best result that passes its audit
    (Radau within 5 mm included: a bang-bang optimum can sit where the fixed-step scheme is
    inaccurate) is kept."""
    model31 = model.with_activation("eq31")
    cmj31 = build_problem(model31)
    n_steps = steps or DEFAULT_STEPS
    T = min(2.0, 1.3 * float(nodal.solution.tf))
    ranked, levels = _pulse_seeds(cmj31, nodal.solution, T, n_steps)
    runs = []
    for k, (_, z0) in enumerate(ranked[:n_best]):
        ck = None if checkpoint is None else f"{checkpoint}.bang-bang{k}"
        runs.append(_stage(cmj31, f"bang-bang-{k}", z0, nodes=0, steps=n_steps,
                           iters=max_iter, verbose=verbose, parameterization="pulse",
                           first_level=levels, checkpoint=ck, resume=resume))
    results = []
    for sol_k, rec_k in runs:
        if not feasible(sol_k):
            continue
        res_k = checked(CMJResult(model=model31, cmj=cmj31, solution=sol_k,
                                  trajectory=sol_k.trajectory, stages=[r[1] for r in runs],
                                  starts=[], parameterization="switching"))
        rec_k["radau_difference_m"] = res_k.radau.get("difference_at_tf_m")
        rec_k["audit_passed"] = res_k.audit.passed
        results.append((res_k.audit.passed, sol_k.J, res_k))
    if not results:
        sol31 = min((r[0] for r in runs), key=lambda s: s.J)
        return checked(CMJResult(model=model31, cmj=cmj31, solution=sol31,
                                 trajectory=sol31.trajectory, stages=[r[1] for r in runs],
                                 starts=[], parameterization="switching"))
    validated = [r for r in results if r[0]]
    if not validated:
        log.warning("no bang-bang result passes its audit (Radau within 5 mm included); "
                    "reporting the best")
    return min(validated or results, key=lambda r: r[1])[2]


def solve_cmj_paper(model: Model, *, nodes: int = 21, quick: bool = False, checkpoint=None,
                    resume: bool = False, verbose: bool = True, max_iter: int | None = None,
                    steps: int | None = None, z0: np.ndarray | None = None) -> CMJResult:
    """The literal formulation (:func:`.problem.build_paper_problem`) solved from the
    lift-off-consistent guess. Kept for comparison: from this guess SLSQP tends to move t_f past
    the first lift-off, where the foot model's dynamics mean nothing."""
    cmj = build_paper_problem(model)
    w = min(nodes, 11) if quick else nodes
    z = liftoff_guess(model, countermovement_profile(model), nodes=w) if z0 is None else z0
    n_steps = steps or (2100 if quick else DEFAULT_STEPS)
    meth = replace(method(model, nodes=w, steps=n_steps, max_iter=max_iter or
                          (40 if quick else 300), checkpoint=checkpoint, resume=resume,
                          verbose=verbose), path_constraints="integral", path_epsilon=1e-6)
    sol = solve(cmj.problem, meth, z0=z)
    rec = _stage_record("paper", sol, cmj, w, n_steps)
    traj = replace(sol.trajectory, events={"liftoff": float(sol.tf)})
    return checked(CMJResult(model=model, cmj=cmj, solution=sol, trajectory=traj,
                             stages=[rec], starts=[], parameterization="linear"))


def verify_with_radau(result: CMJResult, *, rtol: float = 1e-9, atol: float = 1e-9) -> dict:
    """Re-simulate the optimal excitations with scipy's Radau (stiff, adaptive, tight tolerances).

    The acceptance check of the jump: the same controls u(t) (piecewise linear or bang-bang)
    integrated by an independent stiff integrator with the casadi Jacobian, to the optimiser's
    lift-off time and on to Radau's own first F_v = 0 crossing. Returns both jump heights
    (Eq. 33 at lift-off, relative to standing), F_v there and the smallest F_v before.
    """
    from scipy.integrate import solve_ivp

    from ...integrate.reference import exact_rhs

    model, sol = result.model, result.solution
    S = model.symbolic
    f, J, _ = exact_rhs(model, sol.controls)  # the exact model, as every Radau check
    tf = float(sol.tf)
    bw = model.body_weight
    g = model.description.gravity

    def fv(t, y):
        return float(S.grf(y)[1]) / bw

    fv.terminal, fv.direction = True, -1
    x0 = np.asarray(result.cmj.x0, float)  # the problem's initial state (Eq. 2)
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
