"""The shooting map z -> (J, c) of a casadi-backend problem, read off the step map's outputs.

One evaluation: C = control_map(z) (:class:`~musclesim.ocp.stepmap.ControlMap`), then the engine's
forward loop over the R = N + 1 rows (:mod:`musclesim.ocp.engines`), stopped after the event.
J (Eq. 16) and the rows of c (Eqs. 19, 20, 15) are linear interpolations of output rows o at two
grid points:

* with an :class:`~musclesim.ocp.problem.EventTime`: k is the first grid point where the signal
  row has fallen through zero, s = g_{k-1} / (g_{k-1} - g_k), and every row is read as
  o_{k-1} + s (o_k - o_{k-1}): the terminal cost and constraints at the crossing, the running
  cost and the path integrals stopped there (for a fixed k, smooth in z; continuous when the
  crossing moves to the next step);
* otherwise at the final grid point N (k = N, s = 1).

The exact gradient (``Adjoint``) is one reverse sweep with one seed column per function (J and
every row of c read from outputs): the seeds sit on rows k-1 and k, with the derivative of s,
ds/dg_{k-1} = -g_k / (g_{k-1} - g_k)^2 and ds/dg_k = g_{k-1} / (g_{k-1} - g_k)^2, on the
signal row; C̄ goes back to z through the control map's adjoint. ``"nodes"`` path constraints
(rows at sampled grid points) are differentiated through casadi's AD of the whole graph.

A parameter vector whose trajectory does not reach its event on the grid (or whose integration
is not finite) is a failed evaluation (``ok = False``): the step-size safeguard of Fig. 1 step 6
backs off from it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.integrate.events import crossing
from musclesim.ocp.engines import CompiledEngine, LoopEngine
from musclesim.ocp.layout import ShootingLayout
from musclesim.ocp.shooting import EvalBatch
from musclesim.ocp.stepmap import ControlMap, StepMap, build_step_map

_BUILT: dict[tuple, dict[str, Any]] = {}
_MAX_BUILT = 8


def _built(tr: ShootingLayout) -> dict[str, Any]:
    """The step map and engines of a problem under a method's step settings, built once per
    process: the step depends on the problem's functions, x0 and the event, and on the
    method's scheme and path mode, but not on the nodes, the steps, the horizon or z; so the
    stages of a solve strategy (resampled nodes, other horizons: ``dataclasses.replace`` of one
    problem) share one compiled step. The key holds the functions themselves; the last
    ``_MAX_BUILT`` are kept."""
    p, m = tr.problem, tr.method
    ev = p.event
    key = (p.dynamics, p.terminal_cost, p.running_cost, p.terminal_equality,
           p.terminal_inequality, p.path_state_inequality, p.path_control_inequality,
           None if ev is None else (ev.signal, ev.direction), np.asarray(p.x0).tobytes(),
           p.state_names, p.control_names, tr.scheme, m.path_constraints, m.compile, m.engine)
    if key not in _BUILT:
        while len(_BUILT) >= _MAX_BUILT:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = {"map": build_step_map(tr)}
    else:  # most recently used last
        _BUILT[key] = _BUILT.pop(key)
    return _BUILT[key]


class StepShooting:
    """J, c, exact gradients, lane differences and trajectories of one transcription."""

    backend = "casadi"

    def __init__(self, tr: ShootingLayout) -> None:
        self.tr = tr
        p = tr.problem
        self._cache = _built(tr)
        self.map: StepMap = self._cache["map"]
        self.controls = ControlMap(tr)
        self.R = self.controls.rows
        rows = self.map.rows
        self.stop_row = rows["signal"].start if "signal" in rows else -1
        self.n_run = 1 if p.running_cost is not None else 0
        # the functions read from outputs: J, then c without its ordering rows
        self.n_read = 1 + tr.dims.p + tr.dims.k + (tr.n_path if tr.integral_mode else 0)
        self._rows = self._read_rows()
        # what c's output-read rows subtract: epsilon from the path integrals (Eq. 15)
        self._offset = np.zeros(self.n_read - 1)
        if tr.integral_mode and tr.n_path:
            self._offset[-tr.n_path:] = tr.method.path_epsilon
        nadj = self.n_read if tr.integral_mode else 1
        if tr.method.engine == "compiled":
            if ("compiled", nadj) not in self._cache:
                self._cache["compiled", nadj] = CompiledEngine(self.map.step, nadj)
            self.engine = self._cache["compiled", nadj]
        else:
            self.engine = LoopEngine(self.map.step, self.R, nadj)
        self._last: tuple[bytes, np.ndarray, np.ndarray, np.ndarray, int] | None = None
        self._graph: Any = None

    # ------------------------------------------------------------------ reading outputs
    def _run(self, z: np.ndarray):
        z = np.asarray(z, float)
        key = z.tobytes()
        if self._last is None or self._last[0] != key:
            C = self.controls.values(z)
            Y, O, done = self.engine.forward(self.map.y0, C, self.stop_row)
            self._last = (key, Y, O, C, done)
        _, Y, O, _, done = self._last
        return Y, O, done

    def _crossing(self, O: np.ndarray, done: int) -> tuple[int, float] | None:
        """(k, s): rows are read at o_{k-1} + s (o_k - o_{k-1}); None: no event / not finite."""
        if self.stop_row < 0:
            return (self.R - 1, 1.0) if done == self.R else None
        return crossing(O[:done, self.stop_row])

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
        """J and the output-read rows of c from interpolated outputs v: one vector (no,), rows
        of vectors (B, no), or a casadi column (no, 1) (:meth:`symbolic`)."""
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
        tr = self.tr
        parts = [c_read]
        if not tr.integral_mode and tr.n_path:
            P = O[tr.samples][:, self.map.rows["path"]]
            r = tr.dims.r
            parts.append(np.concatenate([P[:, :r].ravel(), P[:, r:].ravel()]))
        if tr.n_order:
            parts.append(tr.params.ordering() @ np.asarray(z, float)[: tr.params.n_params])
        return np.concatenate(parts) if parts else np.zeros(0)

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum (before the event) and success flag for every row of Z."""
        Z = np.atleast_2d(np.asarray(Z, float))
        B, nc = Z.shape[0], self.tr.nc
        J, c, pm = np.full(B, np.nan), np.full((B, nc), np.nan), np.full(B, -np.inf)
        errors: list[str | None] = [None] * B
        for b in range(B):
            try:
                Y, O, done = self._run(Z[b])
                cr = self._crossing(O, done)
                if cr is None:
                    errors[b] = self._failure(done)
                    continue
                k, s = cr
                J[b], c_read = self._values(O[k - 1] + s * (O[k] - O[k - 1]))
                c[b] = self._constraints(Z[b], c_read, O)
                pr = self.map.rows["path"]
                if pr.stop > pr.start:
                    before = self.tr.samples[self.tr.samples < k]
                    if before.size:
                        pm[b] = float(np.max(O[before, pr]))
            except Exception as exc:  # noqa: BLE001 - a failed evaluation, never raised
                errors[b] = f"{type(exc).__name__}: {exc}"
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
        errors = [None if o else (e or "non-finite value in the forward integration")
                  for o, e in zip(ok, errors, strict=True)]
        return EvalBatch(J=J, c=c, path_max=pm, ok=ok, errors=errors)

    def _failure(self, done: int) -> str:
        ev = self.tr.problem.event
        if ev is not None and done == self.R:
            return (f"no {ev.direction} zero crossing of the event signal '{ev.name}' on the "
                    f"grid over the horizon (lengthen the horizon or start from controls that "
                    f"reach the event)")
        return f"the forward integration is not finite after {done} of {self.R - 1} steps"

    # ------------------------------------------------------------------ exact gradients
    def _seeds(self, O: np.ndarray, k: int, s: float) -> np.ndarray:
        """(k + 1, no, n_read) seeds of J and the output-read rows of c (module docstring)."""
        seeds = np.zeros((k + 1, self.map.no, self.n_read))
        for j, row in enumerate(self._rows):
            extra = [row]
            if j == 0 and self.n_run:
                extra.append(self.map.rows["aug"].start)
            for rr in extra:
                seeds[k - 1, rr, j] += 1.0 - s
                seeds[k, rr, j] += s
                if self.stop_row >= 0:
                    g0, g1 = O[k - 1, self.stop_row], O[k, self.stop_row]
                    d = O[k, rr] - O[k - 1, rr]
                    den = (g0 - g1) ** 2
                    seeds[k - 1, self.stop_row, j] += d * (-g1) / den
                    seeds[k, self.stop_row, j] += d * g0 / den
        return seeds

    def exact(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """J, c, dJ/dz and dc/dz by one reverse sweep (NaN when z does not reach the event)."""
        tr = self.tr
        z = np.asarray(z, float)
        nz, nc = tr.nz, tr.nc
        if not tr.integral_mode:
            return self._graph_jacobian(z)
        Y, O, done = self._run(z)
        cr = self._crossing(O, done)
        if cr is None:
            return (float("nan"), np.full(nc, np.nan), np.full(nz, np.nan),
                    np.full((nc, nz), np.nan))
        k, s = cr
        J, c_read = self._values(O[k - 1] + s * (O[k] - O[k - 1]))
        Cbar = self.engine.reverse(Y, self._last[3], self._seeds(O, k, s))
        G = self.controls.vjp(z, Cbar)  # (nz, n_read)
        Jc = np.zeros((nc, nz))
        Jc[: self.n_read - 1] = G[:, 1:].T
        if tr.n_order:
            Jc[nc - tr.n_order:, : tr.params.n_params] = tr.params.ordering()
        return float(J), self._constraints(z, c_read, O), G[:, 0].copy(), Jc

    def _graph_jacobian(self, z: np.ndarray):
        """J, c and their derivatives by casadi AD of the whole z -> (J, c) graph (fixed or free
        t_f; used for "nodes" path constraints)."""
        import casadi as ca

        if self._graph is None:
            zs, Js, cs = self.symbolic()
            self._graph = ca.Function("shoot_jac", [zs], [Js, cs, ca.gradient(Js, zs),
                                                          ca.jacobian(cs, zs)])
        J, c, g, Jc = self._graph(np.asarray(z, float))
        nz, nc = self.tr.nz, self.tr.nc
        return (float(J), np.asarray(c, float).reshape(nc), np.asarray(g, float).reshape(nz),
                np.asarray(Jc, float).reshape(nc, nz))

    def symbolic(self):
        """(z, J, c) as casadi MX expressions, for an nlpsol (fixed or free t_f only)."""
        import casadi as ca

        tr = self.tr
        if tr.problem.event is not None:
            raise MusclesimError("an EventTime problem has no single symbolic NLP graph (the "
                                 "event step is chosen numerically); use nlp='slsqp' or "
                                 "'trust-constr'")
        z = ca.MX.sym("z", tr.nz)
        acc = self.map.step.mapaccum("steps", self.R)
        _, O = acc(ca.DM(self.map.y0), self.controls.symbolic(z).T)
        J, c_read = self._values(O[:, self.R - 1])
        parts = [c_read]
        if tr.n_path and not tr.integral_mode:
            r = self.map.rows
            P = O[r["path"].start:r["path"].stop, [int(g) for g in tr.samples]]
            R = tr.dims.r
            parts += [ca.vec(P[:R, :]), ca.vec(P[R:, :])]
        if tr.n_order:
            parts.append(ca.DM(tr.params.ordering()) @ z[: tr.params.n_params])
        return z, J, (ca.vertcat(*parts) if parts else ca.MX(0, 1))

    # ------------------------------------------------------------------ lane differences
    def lane_differences(self, z: np.ndarray, h: np.ndarray, lanes: int
                         ) -> tuple[np.ndarray, np.ndarray] | None:
        """dJ/dz and dc/dz by forward differences with steps h (physical, exactly representable),
        all perturbations integrated together on SIMD lanes (:mod:`musclesim.native.lane_fd`).
        None when the lanes do not see the base event (the caller then differences serially)."""
        from musclesim.native.lane_fd import LaneFD

        tr = self.tr
        if not tr.integral_mode:
            raise MusclesimError("ForwardDifferences(lanes=...) needs integral path "
                                 "constraints ('integral' or 'summed')")
        z = np.asarray(z, float)
        rec_rows = tuple(self._rows) + ((self.map.rows["aug"].start,) if self.n_run else ())
        if self.stop_row >= 0:
            rec_rows = (self.stop_row, *rec_rows)
        key = ("lanes", lanes, rec_rows)
        if key not in self._cache:
            self._cache[key] = LaneFD(self.map.step, lanes=lanes, stop_row=self.stop_row,
                                      rec_rows=rec_rows)
        lane_fd = self._cache[key]
        Cb = self.controls.values(z)
        N, nc = Cb.shape
        windows = []
        for i, (k, j, val) in enumerate(self.controls.columns(z)):
            if k.size == 0:
                windows.append((N, N, np.zeros((0, nc))))
                continue
            a, b = int(k.min()), int(k.max()) + 1
            rows = Cb[a:b].copy()
            np.add.at(rows, (k - a, j), h[i] * val)
            windows.append((a, b, rows))
        kc, rec = lane_fd.run(self.map.y0, Cb, windows)
        if kc[0] < 0:
            return None
        off = 1 if self.stop_row >= 0 else 0
        if off:
            g0, g1 = rec[:, 0, 0], rec[:, 1, 0]
            with np.errstate(all="ignore"):
                s = g0 / (g0 - g1)
        else:
            s = np.ones(rec.shape[0])
        V = np.zeros((rec.shape[0], self.map.no))  # the recorded rows, read as in evaluate
        V[:, list(rec_rows)] = rec[:, 0] + s[:, None] * (rec[:, 1] - rec[:, 0])
        J, c_read = self._values(V)
        F = np.column_stack([J, c_read])
        nz = z.size
        gJ, Jc = np.zeros(nz), np.zeros((tr.nc, nz))
        ok = kc[1:] >= 0
        with np.errstate(all="ignore"):
            D = (F[1:] - F[0]) / h[:, None]
        gJ[ok] = D[ok, 0]
        Jc[: self.n_read - 1, ok] = D[ok, 1:].T
        gJ[kc[1:] == -1] = np.nan  # no event or not finite: reported by the caller
        if tr.n_order:
            Jc[tr.nc - tr.n_order:, : tr.params.n_params] = tr.params.ordering()
        return gJ, Jc

    # ------------------------------------------------------------------ trajectories
    def trajectory(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Grid times, augmented states and controls of one z, up to the event (the crossing
        state interpolated in its step)."""
        Y, O, done = self._run(z)
        C = self._last[3]
        m = self.tr.problem.m
        t, y, u = C[:, 0], Y[: self.R], C[:, 2:2 + m]
        cr = self._crossing(O, done)
        if self.stop_row >= 0 and cr is not None:
            k, s = cr
            t = np.append(t[:k], t[k - 1] + s * (t[k] - t[k - 1]))
            y = np.vstack([y[:k], y[k - 1] + s * (y[k] - y[k - 1])])
            u = np.vstack([u[:k], u[k - 1] + s * (u[k] - u[k - 1])])
        return {"t": t, "y": y, "u": u, "tf": np.array(t[-1])}

    def event_time(self, z: np.ndarray) -> float:
        """The event time t_e of one z (NaN when there is no crossing)."""
        Y, O, done = self._run(z)
        cr = self._crossing(O, done)
        if cr is None:
            return float("nan")
        k, s = cr
        C = self._last[3]
        return float(C[k - 1, 0] + s * (C[k, 0] - C[k - 1, 0]))
