"""The step contract ``(y_k, c_k) -> (y_{k+1}, o_k)`` of :mod:`musclesim.ocp.stepmap` for a
numpy-backend problem, on a batch of B columns side by side.

The same augmented state y (Eqs. 7-15: x, the running-cost state x_{n+1} of Eq. 9, the
path-constraint integrals x_{n+i} of Eq. 13), the same step inputs
``c_k = [t_k, h_k, u(t_k + c_1 h_k), ..., u(t_k + c_S h_k)]`` in physical time (given by
:class:`~musclesim.ocp.stepmap.ControlMap`; h_N = 0 on the last row) and the same output rows o_k
(``rows``: "signal", "cost", "equality", "inequality", "aug", "path") as the casadi step map, so
that one reader (:class:`musclesim.ocp.shooting.ShootingReader`) reads J and c off both:

    Y_{k+1}, O_k = step(Y_k (ny, B), C_k (nc, B)).

The problem's functions are called per column of the batch, through their vectorised
``batched_*`` twins when the problem has them (Problem docstring), else once per column. Any
exception raised by a problem function, or any non-finite value, makes that column's entries
non-finite (NaN) and, where there was an exception, records its message for that column; it
never propagates (Fig. 1 step 6 backs off from such points).

Two economies keep the numpy loop as cheap as the one it replaced: a zero-length step (h = 0 in
every column: the last row of the grid) is the identity, its rates are not evaluated; and the
scheme's first rate f(t_k, x_k, u(t_k)) is the ``xdot`` of the event signal, evaluated once
(what casadi's common-subexpression elimination does for the casadi map). The terminal rows
("cost", "equality", "inequality": phi, psi, theta of Eqs. 6, 19, 20, scalar functions without
twins) can be left out of a step (``terminal=False``, as
:class:`~musclesim.ocp.engines.NumpyEngine` runs it) and evaluated by
:meth:`NumpyStepMap.terminal` only at the grid points the reader reads.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.integrate.schemes import numpy_namespace
from musclesim.ocp.layout import Dims, ShootingLayout
from musclesim.ocp.problem import Problem

_XP = numpy_namespace()

Errors = list[str | None] | None


def _vec(value: Any, size: int | None = None) -> np.ndarray:
    out = np.asarray(value, dtype=float).reshape(-1)
    if size is not None and out.size != size:
        raise ValueError(f"expected {size} values, got {out.size}")
    return out


def _note(errors: Errors, b: int, exc: Exception) -> None:
    """Record the first exception of column b."""
    if errors is not None and errors[b] is None:
        errors[b] = f"{type(exc).__name__}: {exc}"


def probe_dims_numpy(problem: Problem, tf: float) -> Dims:
    """Sizes p, k, r, q from one call of each function at (0, x0, u) and (t_f, x0)."""
    x0 = np.array(problem.x0, float)
    u = np.clip(np.zeros(problem.m), problem.control_lower, problem.control_upper)

    def size(fn: Callable[..., Any] | None, *args: Any) -> int:
        return 0 if fn is None else int(np.asarray(fn(*args), float).size)

    xdot = np.asarray(problem.dynamics(0.0, x0.copy(), u.copy()), float).reshape(-1)
    if xdot.size != problem.n:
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


class _Columns:
    """A per-column problem function called on a batch, through its vectorised twin if given."""

    def __init__(self, scalar: Callable[..., Any] | None, batched: Callable[..., Any] | None,
                 size: int) -> None:
        self.scalar, self.batched, self.size = scalar, batched, size

    def __call__(self, t: Any, *arrays: np.ndarray, errors: Errors = None) -> np.ndarray:
        """t: a scalar or (1, B) / (B,) times, arrays: (dim, B) each -> (size, B); failed
        columns are NaN (their exception noted in ``errors``)."""
        B = arrays[0].shape[1]
        tt = np.asarray(t, float).reshape(-1)
        if tt.size != B:
            tt = np.full(B, tt[0])
        if self.batched is not None:
            try:
                out = np.asarray(self.batched(tt.copy(), *(a.T for a in arrays)), float)
                return out.reshape(B, self.size).T
            except Exception:  # noqa: BLE001 - the per-column calls say which columns fail
                pass
        out = np.empty((self.size, B))
        for b in range(B):
            try:
                out[:, b] = _vec(self.scalar(float(tt[b]), *(a[:, b].copy() for a in arrays)),
                                 self.size)
            except Exception as exc:  # noqa: BLE001 - any failure is a failed evaluation
                _note(errors, b, exc)
                out[:, b] = np.nan
        return out


class NumpyStepMap:
    """The step map of a numpy-backend transcription (module docstring).

    ``rows``, ``y0``, ``ny``, ``nc``, ``no`` as in :class:`~musclesim.ocp.stepmap.StepMap`;
    ``terminal_rows``: the slice of o holding "cost", "equality" and "inequality";
    :meth:`step` the map itself, :meth:`terminal` its terminal rows alone.
    """

    def __init__(self, tr: ShootingLayout) -> None:
        p, d = tr.problem, tr.dims
        self.n, self.m = p.n, p.m
        self.scheme = tr.scheme
        self.stages = len(tr.scheme.stage_fractions)
        self._f = _Columns(p.dynamics, p.batched_dynamics, p.n)
        self._L = (_Columns(p.running_cost, p.batched_running_cost, 1)
                   if p.running_cost is not None else None)
        self._S = (_Columns(p.path_state_inequality, p.batched_path_state_inequality, d.r)
                   if d.r else None)
        self._C = (_Columns(p.path_control_inequality, p.batched_path_control_inequality, d.q)
                   if d.q else None)
        ev = p.event
        self._g = _Columns(ev.signal, None, 1) if ev is not None else None
        self._sign = -1.0 if ev is not None and ev.direction == "rising" else 1.0
        # phi (None: a zero cost row, as on the casadi map), then psi and theta where present
        self._terminal = [(p.terminal_cost, 1)] + [
            (fn, size) for fn, size in ((p.terminal_equality, d.p), (p.terminal_inequality, d.k))
            if size]
        self.ns = p.n + (1 if p.running_cost is not None else 0)  # integrated by the scheme
        self._path = tr.integral_mode and tr.n_path > 0
        self._summed = tr.method.path_constraints == "summed"
        self.ny, self.nc = tr.n_aug, 2 + self.stages * p.m
        sizes = ([("signal", 1)] if ev is not None else []) + [("cost", 1)] + \
            [(name, k) for name, k in (("equality", d.p), ("inequality", d.k)) if k] + \
            [("aug", tr.n_aug - p.n), ("path", d.r + d.q)]
        edges = np.cumsum([0] + [k for _, k in sizes])
        self.rows = {name: slice(int(edges[i]), int(edges[i + 1]))
                     for i, (name, _) in enumerate(sizes)}
        self.no = int(edges[-1])
        last = "inequality" if d.k else "equality" if d.p else "cost"
        self.terminal_rows = slice(self.rows["cost"].start, self.rows[last].stop)
        self.y0 = np.concatenate([np.asarray(p.x0, float), np.zeros(tr.n_aug - p.n)])

    # ------------------------------------------------------------------ the step
    def step(self, Y: np.ndarray, C: np.ndarray, errors: Errors = None, *,
             terminal: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(Y_{k+1} (ny, B), O_k (no, B)) from Y_k (ny, B) and C_k (nc, B); ``terminal=False``
        leaves the terminal rows NaN; ``errors`` (B entries) receives each column's first
        exception."""
        m, n = self.m, self.n
        t, h = C[0:1], C[1:2]
        us = [C[2 + s * m: 2 + (s + 1) * m] for s in range(self.stages)]
        X = Y[:n]
        O = np.empty((self.no, Y.shape[1]))
        O[self.terminal_rows] = np.nan
        with np.errstate(all="ignore"):
            xdot = None
            if self._g is not None:
                xdot = self._f(t, X, us[0], errors=errors)
                O[self.rows["signal"]] = self._sign * self._g(t, X, us[0], xdot, errors=errors)
            if terminal:
                O[self.terminal_rows] = self.terminal(C[0], X, errors)
            O[self.rows["aug"]] = Y[n:]
            rows0 = self._path_rows(t, X, us[0], errors)  # Eqs. 4, 5 at the step's start
            O[self.rows["path"]] = rows0
            return self._advance(Y, t, h, us, rows0, xdot, errors), O

    def _advance(self, Y: np.ndarray, t: np.ndarray, h: np.ndarray, us: list[np.ndarray],
                 rows0: np.ndarray, xdot: np.ndarray | None, errors: Errors) -> np.ndarray:
        """y_{k+1}: the scheme on (x, x_{n+1}) (Eqs. 1, 7), Eq. 13 by the left rectangle rule."""
        if not np.any(h):
            return Y.copy()  # a zero-length step
        ns = self.ns
        Yn = np.empty_like(Y)
        y = Y[:ns]
        Yn[:ns] = self.scheme.step(self._rhs(t, y, us[0], xdot, errors), t, y, us, h, _XP)
        if self._path:
            viol = np.minimum(-rows0, 0.0) ** 2
            Yn[ns:] = Y[ns:] + h * (viol.sum(axis=0, keepdims=True) if self._summed else viol)
        return Yn

    def _rhs(self, t0: np.ndarray, y0: np.ndarray, u0: np.ndarray, xdot0: np.ndarray | None,
             errors: Errors) -> Callable[[Any, np.ndarray, np.ndarray], np.ndarray]:
        """The rates of x and x_{n+1} (Eqs. 1, 7); the scheme's first call, at (t_k, y_k, u_k),
        reuses the signal's xdot."""

        def rhs(t: Any, y: np.ndarray, u: np.ndarray) -> np.ndarray:
            x = y[:self.n]
            first = xdot0 is not None and t is t0 and y is y0 and u is u0
            f = xdot0 if first else self._f(t, x, u, errors=errors)
            if self._L is None:
                return f
            out = np.empty((self.ns, x.shape[1]))
            out[:self.n], out[self.n:] = f, self._L(t, x, u, errors=errors)
            return out

        return rhs

    def _path_rows(self, t: np.ndarray, X: np.ndarray, U: np.ndarray,
                   errors: Errors) -> np.ndarray:
        parts = []
        if self._S is not None:
            parts.append(self._S(t, X, errors=errors))
        if self._C is not None:
            parts.append(self._C(t, X, U, errors=errors))
        if len(parts) == 1:
            return parts[0]
        return np.vstack(parts) if parts else np.empty((0, X.shape[1]))

    def terminal(self, t: np.ndarray, X: np.ndarray, errors: Errors = None) -> np.ndarray:
        """The terminal rows (phi, psi, theta of Eqs. 6, 19, 20; phi = 0 without a terminal
        cost) at times t (B,) and states X (n, B), one call per column."""
        B = X.shape[1]
        out = np.zeros((self.terminal_rows.stop - self.terminal_rows.start, B))
        with np.errstate(all="ignore"):
            for b in range(B):
                vals = []
                try:
                    for fn, size in self._terminal:
                        vals.append(np.zeros(1) if fn is None else
                                    _vec(fn(float(t[b]), X[:, b].copy()), size))
                    out[:, b] = np.concatenate(vals)
                except Exception as exc:  # noqa: BLE001 - a failed evaluation, never raised
                    _note(errors, b, exc)
                    out[:, b] = np.nan
        return out


def build_numpy_step_map(tr: ShootingLayout) -> NumpyStepMap:
    """The step map of a numpy-backend transcription (module docstring)."""
    return NumpyStepMap(tr)
