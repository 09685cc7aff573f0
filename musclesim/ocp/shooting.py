"""Forward integration of Eq. 22 and the shooting map z -> (J, c) (Eqs. 25-28), numpy backend.

Columns of a batch of parameter vectors are integrated side by side (states are ``(n_aug, B)``),
through the problem's vectorised twins when it has them, else one call per column. Any exception
raised by a problem function, or any non-finite value, marks that column's evaluation as failed
(``ok = False``); it never propagates (Fig. 1 step 6 backs off from such points).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.integrate.schemes import numpy_namespace
from musclesim.ocp.controls import NodalControls
from musclesim.ocp.layout import Dims, ShootingLayout
from musclesim.ocp.problem import Problem


@dataclass
class EvalBatch:
    """Results of evaluating B parameter vectors: J (B,), c (B, nc), path_max (B,), ok (B,)."""

    J: np.ndarray
    c: np.ndarray
    path_max: np.ndarray
    ok: np.ndarray
    errors: list[str | None] = field(default_factory=list)

    @staticmethod
    def concat(parts: list[EvalBatch]) -> EvalBatch:
        return EvalBatch(
            J=np.concatenate([p.J for p in parts]),
            c=np.concatenate([p.c for p in parts], axis=0),
            path_max=np.concatenate([p.path_max for p in parts]),
            ok=np.concatenate([p.ok for p in parts]),
            errors=[e for p in parts for e in p.errors],
        )


def _vec(value: Any, size: int | None = None) -> np.ndarray:
    out = np.asarray(value, dtype=float).reshape(-1)
    if size is not None and out.size != size:
        raise ValueError(f"expected {size} values, got {out.size}")
    return out


def probe_dims_numpy(problem: Problem, tf: float) -> Dims:
    """Sizes p, k, r, q from one call of each function at (0, x0, u) and (t_f, x0)."""
    x0 = np.array(problem.x0, float)
    u = np.clip(np.zeros(problem.m), problem.control_lower, problem.control_upper)

    def size(fn: Callable[..., Any] | None, *args: Any) -> int:
        return 0 if fn is None else int(np.asarray(fn(*args), float).size)

    xdot = np.asarray(problem.dynamics(0.0, x0.copy(), u.copy()), float).reshape(-1)
    if xdot.size != problem.n:
        from musclesim.errors import MusclesimError

        raise MusclesimError(
            f"Problem '{problem.name}': dynamics returned {xdot.size} derivatives for "
            f"{problem.n} states {list(problem.state_names)}"
        )
    return Dims(
        p=size(problem.terminal_equality, tf, x0),
        k=size(problem.terminal_inequality, tf, x0),
        r=size(problem.path_state_inequality, 0.0, x0),
        q=size(problem.path_control_inequality, 0.0, x0, u),
    )


def grid_tau(tr: ShootingLayout, z: np.ndarray) -> np.ndarray:
    """Normalised times of the integration grid points 0..N for one parameter vector z."""
    N = tr.steps_per_arc
    if isinstance(tr.params, NodalControls):
        return np.arange(N + 1) / N
    s = np.asarray(z, float)[: tr.params.n_params]
    edges = np.concatenate([[0.0], s, [1.0]])
    pts = [edges[a] + (edges[a + 1] - edges[a]) * np.arange(N) / N for a in range(tr.arcs)]
    return np.concatenate(pts + [[1.0]])


def grid_controls(tr: ShootingLayout, Z: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Controls at grid indices ``idx`` for every row of Z: (len(idx), m, B), right-continuous."""
    Z = np.atleast_2d(np.asarray(Z, float))
    B = Z.shape[0]
    npar = tr.params.n_params
    idx = np.asarray(idx, int)
    if isinstance(tr.params, NodalControls):
        A = Z[:, :npar].reshape(B, tr.problem.m, tr.params.nodes)
        Wg = tr.params.grid_weights(tr.steps_per_arc)[idx]
        return np.einsum("gw,bmw->gmb", Wg, A)
    arc = np.minimum(idx // tr.steps_per_arc, tr.arcs - 1)
    return np.repeat(tr.params.arc_levels()[arc][:, :, None], B, axis=2)


class _Columns:
    """Call a per-column problem function on a batch, using the vectorised twin if given."""

    def __init__(self, scalar: Callable[..., Any] | None, batched: Callable[..., Any] | None,
                 size: int) -> None:
        self.scalar, self.batched, self.size = scalar, batched, size
        self.error: str | None = None

    def __call__(self, t: np.ndarray, *arrays: np.ndarray) -> np.ndarray:
        """t: (B,), arrays: (dim, B) each -> (size, B); failed columns are NaN."""
        B = t.shape[0]
        if self.batched is not None:
            try:
                out = np.asarray(self.batched(t, *(a.T for a in arrays)), float)
                return out.reshape(B, self.size).T
            except Exception as exc:  # noqa: BLE001 - any failure is a failed evaluation
                self.error = f"{type(exc).__name__}: {exc}"
        out = np.empty((self.size, B))
        for b in range(B):
            try:
                out[:, b] = _vec(self.scalar(float(t[b]), *(a[:, b].copy() for a in arrays)),
                                 self.size)
            except Exception as exc:  # noqa: BLE001
                self.error = self.error or f"{type(exc).__name__}: {exc}"
                out[:, b] = np.nan
        return out


class NumpyShooting:
    """The shooting map of a numpy-backend problem; ``evaluate`` takes a batch of z (B, nz)."""

    backend = "numpy"

    def __init__(self, tr: ShootingLayout) -> None:
        self.tr = tr
        p = tr.problem
        d = tr.dims
        self._f = _Columns(p.dynamics, p.batched_dynamics, p.n)
        self._L = (_Columns(p.running_cost, p.batched_running_cost, 1)
                   if p.running_cost is not None else None)
        self._S = (_Columns(p.path_state_inequality, p.batched_path_state_inequality, d.r)
                   if d.r else None)
        self._C = (_Columns(p.path_control_inequality, p.batched_path_control_inequality, d.q)
                   if d.q else None)
        self._xp = numpy_namespace()
        self._fractions = tr.scheme.stage_fractions
        if isinstance(tr.params, NodalControls):
            self._Wst = tr.params.stage_weights(tr.steps_per_arc, self._fractions)
        else:
            self._levels = tr.params.arc_levels()

    def __getstate__(self) -> dict[str, Any]:
        """Pickle for executors: drop the run-time settings (executor, callback) that cannot
        or need not travel to a worker."""
        from dataclasses import replace

        state = self.__dict__.copy()
        method = replace(self.tr.method, executor=None, callback=None, checkpoint=None,
                         resume=False)
        state["tr"] = replace(self.tr, method=method)
        del state["_xp"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._xp = numpy_namespace()

    # ---------------------------------------------------------------- integration
    def _rhs(self, tf: np.ndarray) -> Callable[[Any, np.ndarray, np.ndarray], np.ndarray]:
        """Rates of x and of the running-cost state (Eqs. 1, 7) in normalised time."""
        n = self.tr.problem.n

        def rhs(tau: Any, Y: np.ndarray, U: np.ndarray) -> np.ndarray:
            t = np.broadcast_to(tf * tau, (1, Y.shape[1])).reshape(-1)
            X = Y[:n]
            parts = [self._f(t, X, U)]
            if self._L is not None:
                parts.append(self._L(t, X, U))
            return tf * np.vstack(parts)

        return rhs

    def _path_rate(self, tf: np.ndarray, tau: Any, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The integrand of Eq. 13 at a grid point (one row per path row, or their sum in
        "summed" mode), in normalised time: accumulated by the left rectangle rule
        (:mod:`musclesim.ocp.stepmap`)."""
        t = np.broadcast_to(tf * tau, (1, X.shape[1])).reshape(-1)
        parts = []
        if self._S is not None:
            parts.append(np.minimum(-self._S(t, X), 0.0) ** 2)
        if self._C is not None:
            parts.append(np.minimum(-self._C(t, X, U), 0.0) ** 2)
        v = np.vstack(parts)
        if self.tr.method.path_constraints == "summed":
            v = v.sum(axis=0, keepdims=True)
        return tf * v

    def _arcs(self, Z: np.ndarray):
        """Yield (tau0 (1,B), h (1,B) or float, stage controls fn(i) -> list of (m,B))."""
        tr = self.tr
        B = Z.shape[0]
        N = tr.steps_per_arc
        S = len(self._fractions)
        npar = tr.params.n_params
        if isinstance(tr.params, NodalControls):
            m, w = tr.problem.m, tr.params.nodes
            A = Z[:, :npar].reshape(B, m, w)
            Wst = self._Wst

            def stage(i: int) -> list[np.ndarray]:
                return [(A @ Wst[i * S + s]).T for s in range(S)]

            yield np.zeros((1, B)), 1.0 / N, stage
        else:
            sw = Z[:, :npar]
            edges = np.concatenate([np.zeros((B, 1)), sw, np.ones((B, 1))], axis=1)
            for a in range(tr.arcs):
                lev = np.repeat(self._levels[a][:, None], B, axis=1)
                h = ((edges[:, a + 1] - edges[:, a]) / N)[None, :]

                def stage(i: int, lev: np.ndarray = lev) -> list[np.ndarray]:
                    return [lev] * S

                yield edges[:, a][None, :], h, stage

    def integrate(self, Z: np.ndarray, record: np.ndarray | None = None):
        """Integrate Eq. 22 for every row of Z; return (y_f (n_aug,B), recorded grid states).

        ``record`` lists grid indices (0..N) whose augmented states are kept, shape
        (len(record), n_aug, B); None keeps the sample points of the path constraints.
        """
        tr = self.tr
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        tf = tr.tf(Z)[None, :]
        rec = tr.samples if record is None else np.asarray(record, int)
        want = {int(g): j for j, g in enumerate(rec)}
        kept = np.full((len(rec), tr.n_aug, B), np.nan)
        Y = np.zeros((tr.n_aug, B))
        Y[: tr.problem.n] = np.asarray(tr.problem.x0, float)[:, None]
        if 0 in want:
            kept[want[0]] = Y
        rhs = self._rhs(tf)
        step = tr.scheme.step
        n = tr.problem.n
        ns = n + (1 if self._L is not None else 0)  # integrated by the scheme
        path = tr.integral_mode and tr.n_path > 0
        g = 0
        with np.errstate(all="ignore"):
            for tau0, h, stage in self._arcs(Z):
                for i in range(tr.steps_per_arc):
                    us = stage(i)
                    Yn = np.array(Y)
                    Yn[:ns] = np.asarray(step(rhs, tau0 + i * h, Y[:ns], us, h, self._xp),
                                         float)
                    if path:
                        Yn[ns:] = Y[ns:] + h * self._path_rate(tf, tau0 + i * h, Y[:n], us[0])
                    Y = Yn
                    g += 1
                    if g in want:
                        kept[want[g]] = Y
                    if not np.any(np.isfinite(Y)):
                        return np.full_like(Y, np.nan), kept
        return Y, kept

    def grid_tau(self, z: np.ndarray) -> np.ndarray:
        """Normalised times of the grid points 0..N for one z."""
        return grid_tau(self.tr, z)

    def grid_controls(self, Z: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Controls at grid indices idx for every row of Z: (len(idx), m, B)."""
        return grid_controls(self.tr, Z, idx)

    # ---------------------------------------------------------------- shooting map
    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum and success flag of every row of Z (Eqs. 25-28)."""
        tr = self.tr
        p = tr.problem
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        for fn in (self._f, self._L, self._S, self._C):
            if fn is not None:
                fn.error = None
        Yf, kept = self.integrate(Z)
        tf = tr.tf(Z)
        n, d = p.n, tr.dims
        J = np.full(B, np.nan)
        c = np.full((B, tr.nc), np.nan)
        pmax = np.full(B, -np.inf)
        groups = tr.constraint_groups()
        errors: list[str | None] = [None] * B
        with np.errstate(all="ignore"):
            samp_S = samp_C = None
            has_path = self._S is not None or self._C is not None
            ts = (tf[None, :] * self._sample_tau(Z)) if has_path else None
            if self._S is not None:
                samp_S = np.stack([self._S(ts[j], kept[j, :n]) for j in range(len(tr.samples))])
            if self._C is not None:
                Ug = self.grid_controls(Z, tr.samples)
                samp_C = np.stack(
                    [self._C(ts[j], kept[j, :n], Ug[j]) for j in range(len(tr.samples))]
                )
            for b in range(B):
                try:
                    xf = Yf[:n, b].copy()
                    Jb = Yf[n, b] if p.running_cost is not None else 0.0
                    if p.terminal_cost is not None:
                        Jb = Jb + float(p.terminal_cost(float(tf[b]), xf))
                    J[b] = Jb
                    if d.p:
                        c[b, groups["terminal_equality"]] = _vec(
                            p.terminal_equality(float(tf[b]), xf), d.p)
                    if d.k:
                        c[b, groups["terminal_inequality"]] = _vec(
                            p.terminal_inequality(float(tf[b]), xf), d.k)
                    if tr.n_path:
                        if tr.integral_mode:
                            off = n + (1 if p.running_cost is not None else 0)
                            c[b, groups["path"]] = Yf[off:, b] - tr.method.path_epsilon
                        else:
                            vals = [v[:, :, b].reshape(-1) for v in (samp_S, samp_C)
                                    if v is not None]
                            c[b, groups["path"]] = np.concatenate(vals)
                    if tr.n_order:
                        c[b, groups["ordering"]] = tr.params.ordering() @ Z[b, : tr.params.n_params]
                    pm = [np.max(v[:, :, b]) for v in (samp_S, samp_C) if v is not None]
                    if pm:
                        pmax[b] = max(pm)
                except Exception as exc:  # noqa: BLE001
                    errors[b] = f"{type(exc).__name__}: {exc}"
                    J[b] = np.nan
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1) & np.all(np.isfinite(Yf), axis=0)
        first = next((fn.error for fn in (self._f, self._L, self._S, self._C)
                      if fn is not None and fn.error), None)
        for b in range(B):
            if not ok[b] and errors[b] is None:
                errors[b] = first or "non-finite state during the forward integration"
        return EvalBatch(J=J, c=c, path_max=pmax, ok=ok, errors=errors)

    def _sample_tau(self, Z: np.ndarray) -> np.ndarray:
        """Normalised times of the sample points, (n_samples, B)."""
        cols = [self.grid_tau(z)[self.tr.samples] for z in Z]
        return np.stack(cols, axis=1)

    def trajectory(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Grid times, augmented states and controls of one z (for the Solution)."""
        tr = self.tr
        z = np.asarray(z, float)
        idx = np.arange(tr.n_grid_steps + 1)
        _, kept = self.integrate(z[None, :], record=idx)
        tf = float(tr.tf(z))
        return {
            "t": tf * self.grid_tau(z),
            "y": kept[:, :, 0],
            "u": self.grid_controls(z[None, :], idx)[:, :, 0],
            "tf": np.array(tf),
        }


