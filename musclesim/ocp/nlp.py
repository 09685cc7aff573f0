"""The NLP of Eqs. 26-28 solved by SQP (Fig. 1, steps 5-6), with the step-size safeguard.

scipy's SLSQP (default) and trust-constr are driven through a wrapper around the cached
evaluations (:mod:`musclesim.ocp.evaluation`), in scaled variables (:mod:`musclesim.ocp.scaling`).

Step-size safeguard (Fig. 1 step 6). scipy offers no hook into the SLSQP line search, so the
evaluation is wrapped: a trial point is *rejected* when

* its forward integration failed (an exception in a problem function, NaN or inf), or
* ``safeguard_margin`` is set and the largest sampled path constraint value (S and C at the
  ``path_points`` grid points) exceeds ``max(0, value at the current iterate) + margin``.

A rejected point is reported to the optimiser as far worse than the current iterate:
``Jhat = Jhat(iterate) + 1e4`` and every scaled constraint violated by 1e4. SLSQP's line search
(an Armijo search on its L1 merit function, each backtrack shortening the step by a factor of at
least 10) therefore shortens the step until the trial point is acceptable; trust-constr shrinks
its trust radius. An SQP asks for derivatives only at the iterate it accepted, so each new point
where a gradient is requested is an *iteration* (progress line, checkpoint, callback, and the
safeguard's reference point); scipy's own callback is not used, because SLSQP calls it with the
first trial point of the line search, before any backtracking. If the optimiser asks for a
gradient at a rejected point (its line search exhausted), the run ends and the last accepted
iterate is returned with an explanatory message. trust-constr also asks for derivatives at
trial points; there iterations are taken from its callback, and the derivatives requested at a
rejected trial point are those of the current iterate.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from musclesim.ocp.evaluation import Evaluator, Record
from musclesim.ocp.layout import ShootingLayout

log = logging.getLogger("musclesim.ocp")

PENALTY = 1e4


@dataclass(frozen=True)
class IterationInfo:
    """One line of progress: iteration, J, max constraint violation, step norm, elapsed s.

    ``J`` and ``max_violation`` are in physical units (max of |psi| and of the positive parts of
    the inequalities); ``step_norm`` is the infinity norm of the step in the scaled variables
    zhat; ``z`` the iterate in physical units; ``replayed`` marks iterations served from a
    checkpoint on resume.
    """

    iteration: int
    J: float
    max_violation: float
    step_norm: float
    elapsed: float
    z: np.ndarray
    replayed: bool = False

    def line(self) -> str:
        tag = "  (replayed from checkpoint)" if self.replayed else ""
        return (f"iter {self.iteration:4d}  J = {self.J: .10e}  max viol = "
                f"{self.max_violation:.3e}  step = {self.step_norm:.3e}  "
                f"elapsed = {self.elapsed:8.2f} s{tag}")


class Rejected(Exception):
    """The optimiser asked for the gradient at a point the safeguard rejected."""

    def __init__(self, zhat: np.ndarray, reason: str) -> None:
        super().__init__(reason)
        self.zhat, self.reason = zhat, reason


@dataclass
class NLPOutcome:
    zhat: np.ndarray
    converged: bool
    message: str
    nit: int


class Progress:
    """Per-iteration reporting, checkpointing and the safeguard's reference point."""

    def __init__(self, tr: ShootingLayout, ev: Evaluator, checkpoint, t_start: float,
                 user_callback: Callable[[IterationInfo], None] | None, zhat0: np.ndarray) -> None:
        self.tr, self.ev, self.checkpoint = tr, ev, checkpoint
        self.t_start, self.user_callback = t_start, user_callback
        self.iteration = 0
        self.prev = np.asarray(zhat0, float).copy()
        self.accepted = self.prev.copy()
        rec = ev.point(self.prev)
        self.ref_path = rec.path_max
        self.history: list[dict[str, Any]] = []
        self.n_replayed_iterations = len(checkpoint.iterations) if checkpoint else 0

    def at_gradient(self, zhat: np.ndarray) -> None:
        """An SQP requests a gradient only at an accepted iterate: report it once."""
        zhat = np.asarray(zhat, float)
        if not np.array_equal(zhat, self.accepted):
            self(zhat)

    def __call__(self, zhat: np.ndarray) -> None:
        """Report the accepted iterate zhat (one progress line, checkpoint, user callback)."""
        zhat = np.asarray(zhat, float).copy()
        self.iteration += 1
        rec = self.ev.point(zhat)
        replayed = self.iteration <= self.n_replayed_iterations
        elapsed = time.perf_counter() - self.t_start
        if replayed and self.checkpoint is not None:
            elapsed = float(self.checkpoint.iterations[self.iteration - 1]["elapsed"])
        info = IterationInfo(
            iteration=self.iteration, J=rec.J, max_violation=self.tr.violation(rec.c),
            step_norm=float(np.max(np.abs(zhat - self.prev))) if zhat.size else 0.0,
            elapsed=elapsed, z=self.ev.z(zhat), replayed=replayed,
        )
        self.prev = zhat
        if rec.ok:
            self.accepted = zhat
            self.ref_path = rec.path_max
        log.info(info.line())
        entry = {"iteration": info.iteration, "J": info.J, "max_violation": info.max_violation,
                 "step_norm": info.step_norm, "elapsed": info.elapsed,
                 "z": info.z.tolist(), "c": rec.c.tolist()}
        self.history.append(entry)
        if self.checkpoint is not None:
            self.checkpoint.add_iteration(entry)
        if self.user_callback is not None:
            self.user_callback(info)


class ScaledFunctions:
    """Scaled objective and constraints with the safeguard's rejection (module docstring)."""

    def __init__(self, tr: ShootingLayout, ev: Evaluator, sJ: float, sc: np.ndarray,
                 progress: Progress) -> None:
        self.tr, self.ev, self.sJ, self.sc, self.progress = tr, ev, sJ, sc, progress
        self.margin = tr.method.safeguard_margin
        self.n_rejected = 0
        # SLSQP asks for gradients only at accepted iterates; trust-constr also at trial points
        self.gradient_means_accepted = tr.method.nlp == "slsqp"

    def rejection(self, rec: Record) -> str | None:
        if not rec.ok:
            return f"integration failed ({rec.error})"
        if self.margin is not None and np.isfinite(rec.path_max):
            limit = max(0.0, self.progress.ref_path) + self.margin
            if rec.path_max > limit:
                return f"path constraint {rec.path_max:.3e} exceeds the safeguard limit {limit:.3e}"
        return None

    def _rec(self, zhat: np.ndarray) -> tuple[Record, str | None]:
        rec = self.ev.point(zhat)
        why = self.rejection(rec)
        return rec, why

    def J(self, zhat: np.ndarray) -> float:
        rec, why = self._rec(zhat)
        if why is not None:
            self.n_rejected += 1
            log.debug("safeguard: trial point rejected: %s", why)
            ref = self.ev.point(self.progress.accepted)
            return float(self.sJ * ref.J + PENALTY)
        return float(self.sJ * rec.J)

    def c(self, zhat: np.ndarray) -> np.ndarray:
        rec, why = self._rec(zhat)
        if why is not None:
            out = np.full(self.tr.nc, PENALTY)
            return out
        return self.sc * rec.c

    def dJ(self, zhat: np.ndarray) -> np.ndarray:
        return self.sJ * self.ev.gradient(self._check(zhat))[0]

    def dc(self, zhat: np.ndarray) -> np.ndarray:
        return self.sc[:, None] * self.ev.gradient(self._check(zhat))[1]

    def _check(self, zhat: np.ndarray) -> np.ndarray:
        """The point whose derivatives to return (see the module docstring)."""
        _, why = self._rec(zhat)
        if not self.gradient_means_accepted:
            # trust-constr: derivatives at a rejected trial point are those of the iterate
            return self.progress.accepted if why is not None else zhat
        if why is not None:
            raise Rejected(np.asarray(zhat, float).copy(), why)
        self.progress.at_gradient(zhat)
        return zhat


def run_scipy(fns: ScaledFunctions, zhat0: np.ndarray, lb: np.ndarray, ub: np.ndarray,
              *, nlp: str, max_iter: int, tol: float) -> NLPOutcome:
    """SLSQP or trust-constr on the scaled problem."""
    from scipy.optimize import Bounds, NonlinearConstraint, minimize

    tr = fns.tr
    neq = tr.n_eq
    bounds = Bounds(lb, ub)

    try:
        if nlp == "slsqp":
            cons = []
            if neq:
                cons.append({"type": "eq", "fun": lambda z: fns.c(z)[:neq],
                             "jac": lambda z: fns.dc(z)[:neq]})
            if tr.nc > neq:
                cons.append({"type": "ineq", "fun": lambda z: -fns.c(z)[neq:],
                             "jac": lambda z: -fns.dc(z)[neq:]})
            res = minimize(fns.J, zhat0, jac=fns.dJ, method="SLSQP", bounds=bounds,
                           constraints=cons, options={"maxiter": max_iter, "ftol": tol})
        else:
            from scipy.optimize import BFGS

            cons = []
            if tr.nc:
                lo = np.concatenate([np.zeros(neq), np.full(tr.nc - neq, -np.inf)])
                cons.append(NonlinearConstraint(fns.c, lo, np.zeros(tr.nc), jac=fns.dc,
                                                hess=BFGS()))
            def cb(intermediate_result: Any) -> None:
                x = np.asarray(intermediate_result.x, float)
                if fns.rejection(fns.ev.point(x)) is None:
                    fns.progress.at_gradient(x)

            res = minimize(fns.J, zhat0, jac=fns.dJ, hess=BFGS(), method="trust-constr",
                           bounds=bounds, constraints=cons, callback=cb,
                           options={"maxiter": max_iter, "gtol": tol, "xtol": tol * 1e-2})
    except Rejected as exc:
        return NLPOutcome(
            zhat=fns.progress.accepted.copy(), converged=False, nit=fns.progress.iteration,
            message=(f"step-size safeguard: the optimiser stopped on a rejected point "
                     f"({exc.reason}); the last accepted iterate is returned. Try a smaller "
                     f"safeguard_margin, more steps, or a different z0"),
        )
    x = np.asarray(res.x, float)
    if fns.rejection(fns.ev.point(x)) is None:
        fns.progress.at_gradient(x)  # the final iterate, if no gradient was asked there
    return NLPOutcome(zhat=x, converged=bool(res.success), message=str(res.message),
                      nit=fns.progress.iteration)
