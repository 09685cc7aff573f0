"""The shooting map z -> (J, c) (Eqs. 25-28), read off a step map's outputs, for both backends.

One evaluation: C = control_map(z) (:class:`~musclesim.ocp.stepmap.ControlMap`: the step inputs
[t_k, h_k, stage controls] of the grid of Eq. 22), then an engine's forward loop
y_{k+1}, o_k = step(y_k, c_k) over the R = N + 1 rows (:mod:`musclesim.ocp.engines`), stopped
after the event; :class:`ShootingReader` then reads J (Eq. 16) and the rows of c (Eqs. 19, 20,
15) off the output rows o (:mod:`musclesim.ocp.stepmap` for their layout):

* with an :class:`~musclesim.ocp.problem.EventTime`: k is the first grid point where the signal
  row has fallen through zero, s = g_{k-1} / (g_{k-1} - g_k) (:mod:`musclesim.integrate.events`),
  and every row is read as o_{k-1} + s (o_k - o_{k-1}): the terminal cost and constraints at the
  crossing, the running cost and the path integrals stopped there (for a fixed k, smooth in z;
  continuous when the crossing moves to the next step);
* otherwise at the final grid point N: o_N;

J = phi + x_{n+1} (Eqs. 6, 9), c = [psi | theta | x_{n+i} - epsilon (Eq. 15) or the sampled path
rows S, C ("nodes") | the ordering rows of switching and pulse times]. The step map and engine
are the backend's: the casadi step Function on the casadi engines
(:class:`~musclesim.ocp.step_shooting.StepShooting`, with exact gradients), or the numpy step
map (:mod:`musclesim.ocp.numpy_stepmap`) on :class:`~musclesim.ocp.engines.NumpyEngine`, a batch
of z side by side (:class:`NumpyShooting`, finite-difference gradients).

A parameter vector whose trajectory does not reach its event on the grid (or whose integration
is not finite) is a failed evaluation (``ok = False``), never an exception: the step-size
safeguard of Fig. 1 step 6 backs off from it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from musclesim.integrate.events import crossing
from musclesim.ocp.engines import NumpyEngine
from musclesim.ocp.layout import ShootingLayout
from musclesim.ocp.numpy_stepmap import build_numpy_step_map
from musclesim.ocp.stepmap import ControlMap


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


@dataclass
class Run:
    """One forward loop of one z: Y (R + 1, ny) with Y[0] = y0, O (R, no), C (R, nc), the rows
    done (a non-finite state, or the event, ends them) and the first exception of a problem
    function (numpy backend) or None."""

    Y: np.ndarray
    O: np.ndarray
    C: np.ndarray
    done: int
    error: str | None = None
    key: bytes = b""


class ShootingReader:
    """J, c, trajectories and event times read off the outputs of a step map (module docstring).

    ``map``: the step map (``rows``, ``y0``, ``ny``, ``nc``, ``no``); ``controls``: its control
    map. Subclasses run the loop (:meth:`_forward`) and may complete output rows that their
    engine leaves out (:meth:`_complete`).
    """

    backend = ""

    def __init__(self, tr: ShootingLayout, step_map: Any, controls: ControlMap) -> None:
        self.tr, self.map, self.controls = tr, step_map, controls
        self.R = controls.rows
        rows = step_map.rows
        self.stop_row = rows["signal"].start if "signal" in rows else -1
        self.n_run = 1 if tr.problem.running_cost is not None else 0
        # the functions read from outputs: J, then c without its ordering rows
        self.n_read = 1 + tr.dims.p + tr.dims.k + (tr.n_path if tr.integral_mode else 0)
        self._rows = self._read_rows()
        # what c's output-read rows subtract: epsilon from the path integrals (Eq. 15)
        self._offset = np.zeros(self.n_read - 1)
        if tr.integral_mode and tr.n_path:
            self._offset[-tr.n_path:] = tr.method.path_epsilon
        self._last: Run | None = None

    # ------------------------------------------------------------------ running
    def _forward(self, Z: np.ndarray) -> list[Run]:
        """One run per row of Z (B, nz)."""
        raise NotImplementedError

    def _complete(self, run: Run, ks: tuple[int, ...]) -> None:
        """Fill the output rows of grid points ks that the engine left out (none here)."""

    def _run(self, z: np.ndarray) -> Run:
        """The run of one z, kept for the next call at the same z (gradient, trajectory)."""
        z = np.asarray(z, float)
        key = z.tobytes()
        if self._last is None or self._last.key != key:
            self._last = self._forward(z[None, :])[0]
            self._last.key = key
        return self._last

    def _runs(self, Z: np.ndarray) -> list[Run]:
        return [self._run(Z[0])] if Z.shape[0] == 1 else self._forward(Z)

    # ------------------------------------------------------------------ reading outputs
    def _crossing(self, run: Run) -> tuple[int, float] | None:
        """(k, s): rows are read at o_{k-1} + s (o_k - o_{k-1}), or at o_k without an event;
        None: no event / not finite."""
        if self.stop_row < 0:
            return (self.R - 1, 1.0) if run.done == self.R else None
        return crossing(run.O[:run.done, self.stop_row]) if run.done >= 2 else None

    def _read(self, run: Run, k: int, s: float) -> np.ndarray:
        """The outputs at the crossing (k, s), or at the final grid point k = N."""
        if self.stop_row < 0:
            self._complete(run, (k,))
            return run.O[k].copy()
        self._complete(run, (k - 1, k))
        return run.O[k - 1] + s * (run.O[k] - run.O[k - 1])

    def _read_rows(self) -> list[int]:
        """Indices into o of the n_read functions (J's cost row first; see _values)."""
        r, tr = self.map.rows, self.tr
        idx = [r["cost"].start]
        aug = list(range(r["aug"].start, r["aug"].stop))
        for name in ("equality", "inequality"):
            if name in r:
                idx += list(range(r[name].start, r[name].stop))
        if tr.integral_mode:
            idx += aug[self.n_run:]
        return idx

    def _values(self, v):
        """J and the output-read rows of c from read outputs v: one vector (no,), rows
        of vectors (B, no), or a casadi column (no, 1) (the casadi ``symbolic`` graph)."""
        run = self.map.rows["aug"].start
        if isinstance(v, np.ndarray):
            F = v[..., self._rows]
            J = F[..., 0] + (v[..., run] if self.n_run else 0.0)
            return J, F[..., 1:] - self._offset
        import casadi as ca

        F = v[self._rows]
        c = F[1:] - self._offset[:, None] if self._offset.size else ca.MX(0, 1)
        return F[0] + (v[run] if self.n_run else 0.0), c

    def _constraints(self, z: np.ndarray, c_read: np.ndarray, O: np.ndarray) -> np.ndarray:
        """c: the output-read rows, the sampled path rows ("nodes"), the ordering rows."""
        tr = self.tr
        parts = [c_read]
        if not tr.integral_mode and tr.n_path:
            P = O[tr.samples][:, self.map.rows["path"]]
            r = tr.dims.r
            parts.append(np.concatenate([P[:, :r].ravel(), P[:, r:].ravel()]))
        if tr.n_order:
            parts.append(tr.params.ordering() @ np.asarray(z, float)[: tr.params.n_params])
        return np.concatenate(parts) if parts else np.zeros(0)

    def _path_max(self, O: np.ndarray, k: int) -> float:
        """The largest sampled path row up to the final grid point, or before the event's."""
        pr = self.map.rows["path"]
        samples = self.tr.samples
        before = samples[samples <= k] if self.stop_row < 0 else samples[samples < k]
        if pr.stop == pr.start or not before.size:
            return -np.inf
        return float(np.max(O[before, pr]))

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum (before the event) and success flag for every row of Z."""
        Z = np.atleast_2d(np.asarray(Z, float))
        B, nc = Z.shape[0], self.tr.nc
        J, c, pm = np.full(B, np.nan), np.full((B, nc), np.nan), np.full(B, -np.inf)
        errors: list[str | None] = [None] * B
        try:
            runs = self._runs(Z)
        except Exception as exc:  # noqa: BLE001 - an engine that raised: every column failed
            return EvalBatch(J=J, c=c, path_max=pm, ok=np.zeros(B, bool),
                             errors=[f"{type(exc).__name__}: {exc}"] * B)
        for b, run in enumerate(runs):
            try:
                cr = self._crossing(run)
                if cr is None:
                    errors[b] = self._failure(run)
                    continue
                k, s = cr
                J[b], c_read = self._values(self._read(run, k, s))
                c[b] = self._constraints(Z[b], c_read, run.O)
                pm[b] = self._path_max(run.O, k)
            except Exception as exc:  # noqa: BLE001 - a failed evaluation, never raised
                errors[b] = f"{type(exc).__name__}: {exc}"
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
        errors = [None if o else (e or run.error or "non-finite value of J or c")
                  for o, e, run in zip(ok, errors, runs, strict=True)]
        return EvalBatch(J=J, c=c, path_max=pm, ok=ok, errors=errors)

    def _failure(self, run: Run) -> str:
        ev = self.tr.problem.event
        if ev is not None and run.done == self.R:
            return (f"no {ev.direction} zero crossing of the event signal '{ev.name}' on the "
                    f"grid over [0, {run.C[-1, 0]:g}] s (lengthen the horizon or start from "
                    f"controls that reach the event)")
        return run.error or (f"the forward integration is not finite after {run.done} of "
                             f"{self.R - 1} steps")

    # ------------------------------------------------------------------ trajectories
    def trajectory(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Grid times, augmented states and controls of one z, up to the event (the crossing
        state interpolated in its step)."""
        run = self._run(z)
        m = self.tr.problem.m
        C = run.C
        t, y, u = C[:, 0], run.Y[: self.R], C[:, 2:2 + m]
        cr = self._crossing(run)
        if self.stop_row >= 0 and cr is not None:
            k, s = cr
            t = np.append(t[:k], t[k - 1] + s * (t[k] - t[k - 1]))
            y = np.vstack([y[:k], y[k - 1] + s * (y[k] - y[k - 1])])
            u = np.vstack([u[:k], u[k - 1] + s * (u[k] - u[k - 1])])
        return {"t": t, "y": y, "u": u, "tf": np.array(t[-1])}

    def event_time(self, z: np.ndarray) -> float:
        """The event time t_e of one z (NaN when there is no crossing)."""
        run = self._run(z)
        cr = self._crossing(run)
        if cr is None:
            return float("nan")
        k, s = cr
        return float(run.C[k - 1, 0] + s * (run.C[k, 0] - run.C[k - 1, 0]))


class NumpyShooting(ShootingReader):
    """The shooting map of a numpy-backend problem: the numpy step map on
    :class:`~musclesim.ocp.engines.NumpyEngine`, every batch of z (B, nz) in one loop, read by
    :class:`ShootingReader`. Picklable, for the executors of the finite differences."""

    backend = "numpy"

    def __init__(self, tr: ShootingLayout) -> None:
        super().__init__(tr, build_numpy_step_map(tr), ControlMap(tr))
        self.engine = NumpyEngine(self.map)

    def _forward(self, Z: np.ndarray) -> list[Run]:
        C = self.controls.values_batch(Z)  # (R, nc, B)
        Y, O, done, errors = self.engine.forward(self.map.y0, C, self.stop_row)
        return [Run(Y=Y[:, :, b], O=O[:, :, b], C=C[:, :, b], done=int(done[b]),
                    error=errors[b]) for b in range(Z.shape[0])]

    def _complete(self, run: Run, ks: tuple[int, ...]) -> None:
        """The terminal rows at the grid points read (the engine leaves them out)."""
        rows, n = self.map.terminal_rows, self.tr.problem.n
        for k in ks:
            if np.isnan(run.O[k, rows]).all():
                err: list[str | None] = [None]
                run.O[k, rows] = self.map.terminal(run.C[k, :1], run.Y[k, :n, None], err)[:, 0]
                run.error = run.error or err[0]

    def __getstate__(self) -> dict[str, Any]:
        """Pickle for executors: drop the run-time settings (executor, callback) that cannot
        or need not travel to a worker, and the kept run."""
        state = self.__dict__.copy()
        method = replace(self.tr.method, executor=None, callback=None, checkpoint=None,
                         resume=False)
        state["tr"] = replace(self.tr, method=method)
        controls = copy.copy(self.controls)
        controls.tr = state["tr"]
        state["controls"] = controls
        state["_last"] = None
        return state
