"""Batched finite-difference gradients of a casadi-backend shooting map (issue 5, item 3).

Forward differences need one integration per variable (169 for the jump); they are independent,
so all of them are evaluated in one call. Three evaluators share the interface of
:class:`~musclesim.ocp.casadi_shooting.CasadiShooting` (``evaluate(Z) -> EvalBatch``), so the
finite-difference formulas, step sizes and bound handling of :mod:`musclesim.ocp.gradients`
apply unchanged (the numbers differ only by round-off):

* :class:`SerialShooting` — one ``Function`` call per perturbed z (the plain reference);
* :class:`ThreadedShooting` — ``Function.map(B, "thread", n)``: all B perturbations in one call,
  split over n threads inside casadi (no Python, no pickling);
* :class:`PrefixShooting` — the same, and each perturbed trajectory starts where it first
  differs from the unperturbed one. A linear nodal control a_j (Eq. 23) acts only on
  (τ_{j−1}, τ_{j+1}), so up to τ_{j−1} the perturbed trajectory *is* the base trajectory: it is
  integrated once and the perturbation starts from its state there. Averaged over the nodes,
  that skips almost half of the steps (169 perturbations of the jump cost ~93 full
  integrations). Rows that are not single-variable perturbations of a common base (t_f, or any
  other batch) are integrated in full.

:func:`fd_gradient` evaluates one gradient with any of them, as
:func:`musclesim.ocp.evaluate_gradient` does.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..ocp.controls import NodalControls
from ..ocp.shooting import EvalBatch

log = logging.getLogger("musclesim.native.batched_fd")


def default_threads() -> int:
    """Threads for ``Function.map``: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _batch(J: np.ndarray, c: np.ndarray, pm: np.ndarray | None = None) -> EvalBatch:
    B = J.size
    ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
    return EvalBatch(J=J, c=c, path_max=np.full(B, np.nan) if pm is None else pm, ok=ok,
                     errors=[None if o else "non-finite value in the forward integration"
                             for o in ok])


@dataclass
class SerialShooting:
    """Evaluate a batch one parameter vector at a time (the reference for the batched paths)."""

    shooting: Any

    @property
    def tr(self):
        return self.shooting.tr

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        Z = np.atleast_2d(np.asarray(Z, float))
        return EvalBatch.concat([self.shooting.evaluate(z[None, :]) for z in Z])

    def exact(self, z: np.ndarray):
        return self.shooting.exact(z)

    def trajectory(self, z: np.ndarray):
        return self.shooting.trajectory(z)


@dataclass
class ThreadedShooting:
    """All rows of a batch in one ``Function.map(B, "thread", threads)`` call."""

    shooting: Any
    threads: int = field(default_factory=default_threads)
    _maps: dict[int, Any] = field(default_factory=dict, repr=False)

    @property
    def tr(self):
        return self.shooting.tr

    def _map(self, fn: Any, B: int, cache: dict, key: Any = None) -> Any:
        k = (key, B)
        if k not in cache:
            cache[k] = fn.map(B, "thread", min(self.threads, B)) if self.threads > 1 \
                else fn.map(B)
        return cache[k]

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        nc = self.tr.nc
        if B == 1:
            return self.shooting.evaluate(Z)
        with np.errstate(all="ignore"):
            J, c, pm = self._map(self.shooting.fun, B, self._maps)(Z.T)
        return _batch(np.asarray(J, float).reshape(B), np.asarray(c, float).reshape(nc, B).T,
                      np.asarray(pm, float).reshape(B))

    def exact(self, z: np.ndarray):
        return self.shooting.exact(z)

    def trajectory(self, z: np.ndarray):
        return self.shooting.trajectory(z)


class PrefixShooting(ThreadedShooting):
    """:class:`ThreadedShooting` that restarts each single-variable perturbation of a nodal
    control from the base trajectory at the first step the perturbation reaches.

    Needs linear or constant nodal controls and ``path_constraints="integral"`` (the constraint
    values then depend on the final augmented state only); otherwise it evaluates as
    :class:`ThreadedShooting`.
    """

    def __init__(self, shooting: Any, threads: int | None = None) -> None:
        super().__init__(shooting, default_threads() if threads is None else threads)
        tr = self.tr
        self.enabled = (isinstance(tr.params, NodalControls) and tr.arcs == 1
                        and (tr.integral_mode or tr.n_path == 0))
        self._tails: dict[int, Any] = {}
        self._tail_maps: dict = {}
        self._base: tuple[bytes, np.ndarray] | None = None
        self.steps_saved = 0
        self.steps_run = 0
        if self.enabled:
            N = tr.steps_per_arc
            S = len(tr.scheme.stage_fractions)
            self._W = tr.params.stage_weights(N, tr.scheme.stage_fractions)  # (N*S, w)
            nz_rows = [np.flatnonzero(self._W[:, j]) for j in range(tr.params.nodes)]
            #: first step whose stage controls a perturbation of node j changes
            self.first_step = np.array([int(r[0]) // S if r.size else N for r in nz_rows])
            self._step = shooting._step_function()

    # ------------------------------------------------------------------ graph pieces
    def _tail(self, k: int) -> Any:
        """Function (y_k, z) -> (J, c): integrate steps k..N-1 from the grid state y_k."""
        if k in self._tails:
            return self._tails[k]
        import casadi as ca

        sh, tr = self.shooting, self.tr
        p = tr.problem
        n, m = p.n, p.m
        N = tr.steps_per_arc
        S = len(tr.scheme.stage_fractions)
        npar = tr.params.n_params
        w = tr.params.nodes
        z = ca.MX.sym("z", tr.nz)
        yk = ca.MX.sym("yk", tr.n_aug)
        tf = z[tr.nz - 1] if p.free_final_time else ca.MX(float(p.final_time))
        L = N - k
        if L > 0:
            A = ca.reshape(z[:npar], w, m)
            Wk = ca.DM(self._W[k * S:])
            U = ca.reshape((Wk @ A).T, m * S, L)
            idx = ca.DM(np.arange(k, N)[None, :])
            Y = self._step.mapaccum("tail", L)(yk, idx / N, ca.DM.ones(1, L) / N,
                                                ca.repmat(tf, 1, L), U)
            yf = Y[:, L - 1]
        else:
            yf = yk
        J, parts = sh.terminal_terms(yf, tf)
        if tr.n_path:
            off = n + (1 if p.running_cost is not None else 0)
            parts.append(yf[off:] - tr.method.path_epsilon)
        c = ca.vertcat(*parts) if parts else ca.MX(0, 1)
        self._tails[k] = ca.Function(f"tail_{k}", [yk, z], [J, c])
        return self._tails[k]

    def _base_grid(self, base: np.ndarray) -> np.ndarray:
        key = base.tobytes()
        if self._base is None or self._base[0] != key:
            self._base = (key, np.asarray(self.shooting.traj_fun(base), float))
            self.steps_run += self.tr.steps_per_arc
        return self._base[1]

    # ------------------------------------------------------------------ evaluation
    def starts(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(base z, start step of every row): rows equal to the column-wise mode of Z except in
        one nodal variable start at that node's first affected step; others at 0."""
        tr = self.tr
        base = np.empty(Z.shape[1])
        for i in range(Z.shape[1]):
            vals, counts = np.unique(Z[:, i], return_counts=True)
            base[i] = vals[np.argmax(counts)]
        changed = Z != base[None, :]
        start = np.zeros(Z.shape[0], int)
        npar, w = tr.params.n_params, tr.params.nodes
        for b in range(Z.shape[0]):
            idx = np.flatnonzero(changed[b])
            if idx.size == 0:
                start[b] = tr.steps_per_arc
            elif idx.size == 1 and idx[0] < npar:
                start[b] = self.first_step[idx[0] % w]
        return base, start

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        if not self.enabled or B < 3:
            return super().evaluate(Z)
        base, start = self.starts(Z)
        if not np.any(start > 0):
            return super().evaluate(Z)
        N = self.tr.steps_per_arc
        Yb = self._base_grid(base)
        nc = self.tr.nc
        J = np.full(B, np.nan)
        c = np.full((B, nc), np.nan)
        with np.errstate(all="ignore"):
            for k in np.unique(start):
                rows = np.flatnonzero(start == k)
                if k == 0:
                    sub = super().evaluate(Z[rows])
                    J[rows], c[rows] = sub.J, sub.c
                    continue
                fn = self._map(self._tail(int(k)), rows.size, self._tail_maps, int(k))
                Jk, ck = fn(np.repeat(Yb[:, [k]], rows.size, axis=1), Z[rows].T)
                J[rows] = np.asarray(Jk, float).reshape(rows.size)
                c[rows] = np.asarray(ck, float).reshape(nc, rows.size).T
        self.steps_run += int(np.sum(N - start))
        self.steps_saved += int(np.sum(start))
        return _batch(J, c)


def fd_gradient(problem, method, z: np.ndarray, *, evaluator: str = "prefix",
                threads: int | None = None) -> dict[str, Any]:
    """J, c, dJ/dz, dc/dz at z by the method's finite differences (``method.gradient`` must be
    "forward" or "central") with the chosen evaluator: "serial", "map" (casadi's own
    ``Function.map``, as ``solve`` uses), "threaded" or "prefix".

    Same scaling and step rules as :func:`musclesim.ocp.evaluate_gradient`; returns its keys
    plus ``shooting`` (the evaluator object, e.g. for ``steps_saved``).
    """
    from ..ocp.evaluation import Evaluator
    from ..ocp.gradients import BatchRunner
    from ..ocp.scaling import Scaling
    from ..ocp.solve import _build

    if method.gradient not in ("forward", "central"):
        raise ValueError(f"fd_gradient needs gradient='forward' or 'central', got "
                         f"'{method.gradient}'")
    tr, sh = _build(problem, method)
    if evaluator == "serial":
        ev_sh: Any = SerialShooting(sh)
    elif evaluator == "map":
        ev_sh = sh
    elif evaluator == "threaded":
        ev_sh = ThreadedShooting(sh, threads or default_threads())
    elif evaluator == "prefix":
        ev_sh = PrefixShooting(sh, threads)
    else:
        raise ValueError(f"evaluator must be serial, map, threaded or prefix: '{evaluator}'")
    z = np.asarray(z, float).reshape(-1)
    D = Scaling.variables(tr.lb, tr.ub, z, method.scaling)
    ev = Evaluator(tr, ev_sh, BatchRunner(ev_sh, None), D)
    rec = ev.point(z / D)
    gJ, Jc = ev.gradient(z / D)
    return {"J": rec.J, "c": rec.c, "dJ": gJ / D, "dc": Jc / D[None, :], "ok": rec.ok,
            "integrations": ev.integrations, "shooting": ev_sh}
