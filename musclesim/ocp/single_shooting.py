"""Single shooting, the paper's parameter optimisation (Eqs. 16-28, Fig. 1), as a
:class:`~musclesim.ocp.transcription.Transcription`: w = z (the nodal controls, Eq. 23, and
t_f, Eq. 24), J and c by forward integration (one step map per backend, read by one reader,
:mod:`musclesim.ocp.shooting`: the numpy step map on the numpy engine, or the casadi step map
run by the method's engine, :mod:`musclesim.ocp.step_shooting`), their gradients by the
method's differentiation, and an SQP or IPOPT iteration with progress lines and checkpoints."""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from collections.abc import Iterator

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.checkpoint import Checkpoint
from musclesim.ocp.controls import NodalControls
from musclesim.ocp.differentiation import Adjoint
from musclesim.ocp.evaluation import Evaluator
from musclesim.ocp.gradients import BatchRunner
from musclesim.ocp.layout import ShootingLayout, build_layout
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.nlp import NLPOutcome, Progress, ScaledFunctions, run_scipy
from musclesim.ocp.numpy_stepmap import probe_dims_numpy
from musclesim.ocp.problem import Problem
from musclesim.ocp.scaling import Scaling
from musclesim.ocp.shooting import NumpyShooting
from musclesim.ocp.solution import Solution, Trajectory
from musclesim.ocp.transcription import Transcription

log = logging.getLogger("musclesim.ocp")

@contextlib.contextmanager
def _verbose(enabled: bool) -> Iterator[None]:
    """Show the ``musclesim.ocp`` INFO lines on stdout unless logging is configured already."""
    if not enabled or log.handlers or logging.getLogger().handlers:
        yield
        return
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    old = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(old)


def _fingerprint(problem: Problem, tr: ShootingLayout) -> dict:
    ft = problem.final_time
    return {
        "name": problem.name,
        "states": list(problem.state_names),
        "controls": list(problem.control_names),
        "x0": [float(v) for v in problem.x0],
        "final_time": repr(ft),
        "lower": [float(v) for v in problem.control_lower],
        "upper": [float(v) for v in problem.control_upper],
        "backend": problem.backend,
        "dims": [tr.dims.p, tr.dims.k, tr.dims.r, tr.dims.q],
        "functions": [fn is not None for fn in (
            problem.terminal_cost, problem.running_cost, problem.terminal_equality,
            problem.terminal_inequality, problem.path_state_inequality,
            problem.path_control_inequality)],
    }


def _build(problem: Problem, method: ParameterOptimization):
    """The transcription and the shooting map: the numpy step map on the numpy engine (backend
    "numpy", :class:`~musclesim.ocp.shooting.NumpyShooting`) or the casadi step map run by the
    method's engine (backend "casadi", :mod:`musclesim.ocp.step_shooting`)."""
    event = problem.event
    if problem.free_final_time:
        tf_guess = problem.final_time.guess
    elif event is not None:
        tf_guess = event.horizon
    else:
        tf_guess = float(problem.final_time)
    if event is not None:
        from musclesim.ocp.events import check_event_method

        check_event_method(problem, method)
    if problem.backend == "numpy":
        if isinstance(method.gradient, Adjoint):
            raise MusclesimError("gradient=Adjoint() ('exact') needs backend='casadi' (reverse "
                                 "sweeps of the step map); use forward or central differences "
                                 "with numpy")
        for what, bad in (("nlp='ipopt'", method.nlp == "ipopt"),
                          ("engine='compiled'", method.engine == "compiled")):
            if bad:
                raise MusclesimError(f"{what} needs backend='casadi' (a casadi graph of the step "
                                     f"map); the numpy backend runs the numpy step map")
        tr = build_layout(problem, method, probe_dims_numpy(problem, tf_guess))
        return tr, NumpyShooting(tr)
    from musclesim.ocp.step_shooting import StepShooting
    from musclesim.ocp.stepmap import probe_dims_casadi

    tr = build_layout(problem, method, probe_dims_casadi(problem))
    return tr, StepShooting(tr)


def _control_fn(tr: ShootingLayout, z: np.ndarray):
    """u(t) at absolute times t; the nodes and switching times are in the normalised time of the
    grid, t / t_f (Eq. 21), whose span with an EventTime is the horizon T."""
    npar = tr.params.n_params
    params = tr.params
    span = float(tr.tf(z))

    def fn(t: np.ndarray) -> np.ndarray:
        return params.values(z[:npar], np.clip(np.asarray(t, float) / span, 0.0, 1.0))

    return fn


def _trajectory(tr: ShootingLayout, shooting, z: np.ndarray) -> Trajectory:
    data = shooting.trajectory(z)
    p = tr.problem
    y = data["y"]
    extra = {}
    col = p.n
    if p.running_cost is not None:
        extra["running_cost"] = y[:, col]
        col += 1
    for i in range(col, tr.n_aug):
        extra[f"path_integral_{i - col}"] = y[:, i]
    events = {p.event.name: shooting.event_time(z)} if p.event is not None else {}
    return Trajectory(t=data["t"], x=y[:, : p.n], u=data["u"], state_names=p.state_names,
                      control_names=p.control_names, extra=extra, events=events)


def _message(tr: ShootingLayout, out: NLPOutcome, c: np.ndarray, sc: np.ndarray,
             feas_tol: float) -> tuple[bool, str]:
    groups = tr.constraint_groups()
    worst_name, worst = None, 0.0
    for name, sl in groups.items():
        vals = (sc * c)[sl]
        if vals.size == 0:
            continue
        v = np.abs(vals) if name == "terminal_equality" else np.maximum(vals, 0.0)
        if float(np.max(v)) > worst:
            worst_name, worst = name, float(np.max(v))
    feasible = worst <= feas_tol
    hint = ("try more nodes, more steps, a different z0, wider final-time bounds, or check that "
            "the constraints can be met")
    if out.converged and feasible:
        return True, f"converged: {out.message}"
    if not feasible:
        raw = c[groups[worst_name]]
        return False, (f"{worst_name} constraint violated by {worst:.3e} (scaled; raw values "
                       f"{np.array2string(raw, precision=3, threshold=6)}) after {out.nit} "
                       f"iterations; {hint}. Optimiser: {out.message}")
    if out.nit >= tr.method.max_iter:
        return False, (f"iteration limit reached (max_iter={tr.method.max_iter}); the point is "
                       f"feasible but not proven optimal: raise max_iter or restart from sol.z. "
                       f"Optimiser: {out.message}")
    return False, f"the optimiser stopped: {out.message}; {hint}"



class SingleShooting(Transcription):
    """The parameter optimisation of ``problem`` by ``method`` (module docstring); ``layout``
    is z's layout and the grid, ``shooting`` the map from z to J and c."""

    name = "single shooting"

    def __init__(self, problem: Problem, method: ParameterOptimization) -> None:
        self.problem, self.method = problem, method
        self.layout, self.shooting = _build(problem, method)

    @staticmethod
    def supports(problem: Problem, method: ParameterOptimization) -> str | None:
        return None  # _build names what a backend cannot do

    @property
    def nw(self) -> int:
        return self.layout.nz

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.layout.lb.copy(), self.layout.ub.copy()

    def guess(self, start: np.ndarray | Solution | None = None) -> np.ndarray:
        """z from None (the default guess: mid-range controls or evenly spread switching
        times, the final-time guess), a z vector (clipped into the bounds) or a single-shooting
        Solution (its z)."""
        tr = self.layout
        if start is None:
            return tr.guess.copy()
        if isinstance(start, Solution):
            start = start.z
        if isinstance(start, Trajectory):
            raise MusclesimError("single shooting starts from z (its nodal controls and t_f), "
                                 "not from a Trajectory; resample the trajectory's controls "
                                 "onto the nodes (e.g. multiple_shooting.nodal_guess)")
        z = np.asarray(start, float).reshape(-1)
        if z.size != tr.nz:
            horizon = tr.time_parameter and self.problem.event is not None
            raise MusclesimError(f"z0 has {z.size} entries; this problem has {tr.nz} "
                                 f"parameters ({tr.params.n_params} control parameters"
                                 f"{' + t_f' if self.problem.free_final_time else ''}"
                                 f"{' + horizon' if horizon else ''})")
        clipped = np.clip(z, tr.lb, tr.ub)
        if np.any(clipped != z):
            log.warning("z0 was clipped into the bounds")
        return clipped

    def evaluate(self, w: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        ev = self.shooting.evaluate(np.asarray(w, float).reshape(1, -1))
        if not ev.ok[0]:
            raise MusclesimError(f"z does not integrate: {ev.errors[0]}")
        c = ev.c[0]
        return float(ev.J[0]), {name: c[sl].copy()
                                for name, sl in self.layout.constraint_groups().items()}

    def constraint_kinds(self) -> dict[str, str]:
        return {name: "eq" if name == "terminal_equality" else "ineq"
                for name in self.layout.constraint_groups()}

    def derivatives(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dJ/dz and dc/dz by the method's differentiation (as :meth:`solve` uses them)."""
        tr, D = self.layout, np.ones(self.layout.nz)
        ev = Evaluator(tr, self.shooting, BatchRunner(self.shooting, self.method.executor), D)
        gJ, Jc = ev.gradient(np.asarray(w, float).reshape(-1))
        return gJ, Jc

    def trajectory(self, w: np.ndarray) -> Trajectory:
        return _trajectory(self.layout, self.shooting, np.asarray(w, float).reshape(-1))

    def solve(self, w0: np.ndarray, *, warm: bool = False) -> Solution:
        """Fig. 1 from z0 = w0 (physical units): scaling, checkpoint (``method.checkpoint``,
        ``method.resume``), the SQP or IPOPT iteration, the :class:`Solution`."""
        del warm  # SQP has no barrier parameter to choose
        t_start = time.perf_counter()
        tr, method, shooting = self.layout, self.method, self.shooting
        if isinstance(tr.params, NodalControls) and tr.steps_per_arc % tr.params.intervals:
            log.warning("steps=%d is not a multiple of the %d control intervals: control kinks "
                        "fall inside steps, which lowers the integration order",
                        tr.steps_per_arc, tr.params.intervals)
        z_init = self.guess(w0)
        D = Scaling.variables(tr.lb, tr.ub, z_init, method.scaling)
        checkpoint = None
        if method.checkpoint is not None:
            header = {"problem": _fingerprint(self.problem, tr), "settings": method.settings(),
                      "nz": tr.nz, "D": D.tolist(), "z0hat": (z_init / D).tolist()}
            checkpoint = Checkpoint(method.checkpoint, header)
            checkpoint.start(resume=method.resume)
            if method.resume:
                D = np.asarray(checkpoint.header["D"], float)
                z_init = np.asarray(checkpoint.header["z0hat"], float) * D
                log.info("resuming from %s: %d iterations and %d evaluations on file",
                         method.checkpoint, len(checkpoint.iterations),
                         len(checkpoint.evaluations))
        try:
            with _verbose(method.verbose):
                return _solve(tr, shooting, method, z_init, D, checkpoint, t_start)
        finally:
            if checkpoint is not None:
                checkpoint.close()

    def solution_at(self, z: np.ndarray, *,
                    message: str = "evaluated at the given z (not optimised)") -> Solution:
        """The :class:`Solution` at a given z, without optimising."""
        t_start = time.perf_counter()
        tr, shooting = self.layout, self.shooting
        z = np.asarray(z, float).reshape(-1)
        if z.size != tr.nz:
            raise MusclesimError(f"solution_at: z has {z.size} entries; this problem has "
                                 f"{tr.nz}")
        D = np.ones(tr.nz)
        ev = Evaluator(tr, shooting, BatchRunner(shooting, None), D)
        rec = ev.point(z)
        return _finish(tr, shooting, ev, z, bool(rec.ok),
                       message if rec.ok else str(rec.error), 0, t_start, (), 1.0,
                       np.ones(tr.nc))


def _solve(tr, shooting, method, z_init, D, checkpoint, t_start) -> Solution:
    runner = BatchRunner(shooting, method.executor)
    ev = Evaluator(tr, shooting, runner, D, checkpoint)
    zhat0 = z_init / D
    base = ev.point(zhat0)
    if not base.ok:
        return _finish(tr, shooting, ev, zhat0, False,
                       f"the initial guess does not integrate ({base.error}); give a z0 whose "
                       f"forward integration succeeds (smaller controls, shorter t_f, more steps)",
                       0, t_start, (), 1.0, np.ones(tr.nc))
    _, dc0 = ev.gradient(zhat0)
    sJ, sc = Scaling.functions(base.J, dc0, method.scaling)
    progress = Progress(tr, ev, checkpoint, t_start, method.callback, zhat0)
    log.info("parameter optimisation: %d variables, %d constraints (%d equality), %d steps "
             "(%s), nlp=%s, gradient=%s; J(z0) = %.6e, max viol = %.3e", tr.nz, tr.nc, tr.n_eq,
             tr.n_grid_steps, tr.scheme.name, method.nlp, method.gradient.name, base.J,
             tr.violation(base.c))
    rejected = 0
    if method.nlp == "ipopt":
        from musclesim.ocp.ipopt import run_ipopt

        out = run_ipopt(tr, shooting, ev, progress, zhat0, D, sJ, sc)
    else:
        fns = ScaledFunctions(tr, ev, sJ, sc, progress)
        out = run_scipy(fns, zhat0, ev.lb_hat, ev.ub_hat, nlp=method.nlp,
                        max_iter=method.max_iter, tol=method.tol)
        rejected = fns.n_rejected
    zhat = out.zhat
    rec = ev.point(zhat)
    if not rec.ok:
        zhat = progress.accepted
        rec = ev.point(zhat)
    feas_tol = max(1e-6, 100.0 * method.tol)
    ok, msg = _message(tr, out, rec.c, sc, feas_tol)
    return _finish(tr, shooting, ev, zhat, ok, msg, out.nit, t_start, tuple(progress.history),
                   sJ, sc, rejected)


def _finish(tr, shooting, ev, zhat, ok, msg, nit, t_start, history, sJ, sc,
            rejected: int = 0) -> Solution:
    z = ev.z(zhat)
    rec = ev.point(zhat)
    groups = tr.constraint_groups()
    constraints = {name: rec.c[sl].copy() for name, sl in groups.items()}
    traj = _trajectory(tr, shooting, z) if rec.ok else None
    extra = {}
    tf = float(tr.tf(z))
    if tr.problem.event is not None:  # t_f is the event time; the grid spans the horizon T
        extra["horizon"] = tf
        extra["event_time"] = tf = shooting.event_time(z) if rec.ok else float("nan")
    log.info("%s: J = %.10g, max violation %.3e, %d iterations, %d evaluations, %d gradients, "
             "%.2f s", "success" if ok else "FAILED", rec.J, tr.violation(rec.c), nit, ev.nfev,
             ev.ngev, time.perf_counter() - t_start)
    if not ok:
        log.warning(msg)
    return Solution(
        success=ok, message=msg, z=z, J=rec.J, constraints=constraints,
        max_violation=tr.violation(rec.c), nit=nit, nfev=ev.nfev, ngev=ev.ngev,
        integrations=ev.integrations, wall_time=time.perf_counter() - t_start,
        tf=tf, trajectory=traj, history=history, _control_fn=_control_fn(tr, z),
        info={"objective_scale": sJ, "constraint_scale": np.asarray(sc), "variable_scale": ev.D,
              "steps": tr.n_grid_steps, "replayed": ev.replayed, "rejected": rejected,
              **extra},
    )
