"""Finite-difference gradients of the shooting map (Fig. 1, step 4) and where they run.

Steps are taken in the scaled variables zhat (:mod:`musclesim.ocp.scaling`), where every variable
is of order one:

* forward differences (default, as in the paper): ``h_i = r * max(1, |zhat_i|)`` with
  ``r = sqrt(eps) ~ 1.5e-8`` (``fd_step`` overrides r), which balances the truncation error
  O(h f'') against the rounding error O(eps |f| / h) of a smooth map; the fixed-step integration
  (same grid for every perturbation) keeps z -> J smooth, so this balance holds;
* central differences: ``r = eps**(1/3) ~ 6e-6`` for the O(h^2) truncation error.

A step that would leave the bounds is reversed (forward) or replaced by the one-sided second-order
formula ``(-3 f0 + 4 f(h) - f(2h)) / (2h)`` pointing into the box (central). If a perturbed
integration fails, the opposite direction is tried; if that fails too the column is set to zero
and reported. Every step is made exactly representable (``h = (zhat + h) - zhat``).

The perturbed integrations of one gradient are evaluated as one batch: vectorised across columns
when the problem has batched twins (numpy) or through ``Function.map`` (casadi), and/or split into
chunks submitted to any ``concurrent.futures.Executor`` (a process pool, or a dask.distributed
Client's executor), one chunk per worker. Results are reassembled in order, so they do not
depend on how the work was split.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from musclesim.ocp.shooting import EvalBatch

EPS = float(np.finfo(float).eps)
FORWARD_STEP = EPS**0.5
CENTRAL_STEP = EPS ** (1.0 / 3.0)


def _evaluate_chunk(shooting, Z: np.ndarray) -> EvalBatch:
    """Module-level so that a process pool can pickle it."""
    return shooting.evaluate(Z)


@dataclass
class BatchRunner:
    """Evaluate batches of parameter vectors in-process or over an executor."""

    shooting: object
    executor: Executor | None = None
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.workers is None:
            w = getattr(self.executor, "_max_workers", None)
            self.workers = int(w) if w else (os.cpu_count() or 1)

    def __call__(self, Z: np.ndarray) -> EvalBatch:
        Z = np.atleast_2d(Z)
        if self.executor is None or Z.shape[0] == 1:
            return self.shooting.evaluate(Z)
        chunks = np.array_split(Z, min(self.workers, Z.shape[0]))
        futures = [self.executor.submit(_evaluate_chunk, self.shooting, ch) for ch in chunks]
        return EvalBatch.concat([f.result() for f in futures])


@dataclass
class FDResult:
    """Gradient of J and Jacobian of c with respect to zhat, and bookkeeping."""

    gJ: np.ndarray
    Jc: np.ndarray
    evaluations: int
    failed_columns: list[int]


def forward_steps(zhat: np.ndarray, ub: np.ndarray, rel_step: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(h, sign): the forward-difference steps h = r max(1, |zhat|) (module docstring) and the
    direction of each, reversed where zhat + h would leave the upper bound."""
    h = (FORWARD_STEP if rel_step is None else rel_step) * np.maximum(1.0, np.abs(zhat))
    return h, np.where(zhat + h > ub, -1.0, 1.0)


def finite_difference(
    values: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    zhat: np.ndarray,
    f0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    *,
    kind: str = "forward",
    rel_step: float | None = None,
) -> FDResult:
    """Finite differences of ``values`` at ``zhat``.

    ``values(Zhat (B, nz)) -> (F (B, 1 + nc), ok (B,))`` evaluates [J, c] at each row;
    ``f0`` is [J, c] at ``zhat``. Returns d[J, c]/dzhat.
    """
    zhat = np.asarray(zhat, float)
    nz = zhat.size
    if kind == "forward":
        h, sign = forward_steps(zhat, ub, rel_step)
        step = ((zhat + sign * h) - zhat)
        Z = zhat[None, :] + np.diag(step)
        F, ok = values(Z)
        evals = nz
        bad = np.flatnonzero(~ok)
        if bad.size:  # try the other direction
            step[bad] = (zhat[bad] - sign[bad] * h[bad]) - zhat[bad]
            Zr = zhat[None, :] + np.diag(step)[bad]
            Fr, okr = values(Zr)
            evals += bad.size
            F[bad], ok[bad] = Fr, okr
        D = (F - f0[None, :]) / step[:, None]
    else:
        h = (CENTRAL_STEP if rel_step is None else rel_step) * np.maximum(1.0, np.abs(zhat))
        up_ok = zhat + h <= ub
        lo_ok = zhat - h >= lb
        # columns: central (+h, -h), forward one-sided (+h, +2h), backward one-sided (-h, -2h)
        mode = np.where(up_ok & lo_ok, 0, np.where(up_ok, 1, 2))
        a = np.where(mode == 0, h, np.where(mode == 1, h, -h))
        b = np.where(mode == 0, -h, np.where(mode == 1, 2 * h, -2 * h))
        a = (zhat + a) - zhat
        b = (zhat + b) - zhat
        Z = np.concatenate([zhat[None, :] + np.diag(a), zhat[None, :] + np.diag(b)])
        F, okall = values(Z)
        evals = 2 * nz
        Fa, Fb = F[:nz], F[nz:]
        ok = okall[:nz] & okall[nz:]
        D = np.where(
            (mode == 0)[:, None],
            (Fa - Fb) / (a - b)[:, None],
            (-3.0 * f0[None, :] + 4.0 * Fa - Fb) / b[:, None],
        )
    bad = [int(i) for i in np.flatnonzero(~ok)]
    D[bad] = 0.0
    D = np.where(np.isfinite(D), D, 0.0)
    return FDResult(gJ=D[:, 0].copy(), Jc=D[:, 1:].T.copy(), evaluations=evals, failed_columns=bad)
