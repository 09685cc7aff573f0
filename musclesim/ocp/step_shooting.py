"""The shooting map z -> (J, c) of a casadi-backend problem: the casadi step map
(:mod:`musclesim.ocp.stepmap`) run by the method's engine (:mod:`musclesim.ocp.engines`), read by
:class:`~musclesim.ocp.shooting.ShootingReader` (J, Eq. 16, and c, Eqs. 19, 20, 15: at the
event crossing (k, s), or at the final grid point N), with what only casadi gives:

* the exact gradient (``Adjoint``): one reverse sweep with one seed column per function (J and
  every row of c read from outputs): the seeds sit on rows k-1 and k, with the derivative of s,
  ds/dg_{k-1} = -g_k / (g_{k-1} - g_k)^2 and ds/dg_k = g_{k-1} / (g_{k-1} - g_k)^2, on the
  signal row; C̄ goes back to z through the control map's adjoint. ``"nodes"`` path constraints
  (rows at sampled grid points) are differentiated through casadi's AD of the whole graph;
* the symbolic z -> (J, c) graph for IPOPT (fixed or free t_f);
* forward differences on SIMD lanes (compiled engine).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.engines import CompiledEngine, LoopEngine
from musclesim.ocp.layout import ShootingLayout
from musclesim.ocp.shooting import Run, ShootingReader
from musclesim.ocp.stepmap import ControlMap, build_step_map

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


class StepShooting(ShootingReader):
    """J, c, exact gradients, lane differences and trajectories of one transcription."""

    backend = "casadi"

    def __init__(self, tr: ShootingLayout) -> None:
        cache = _built(tr)
        super().__init__(tr, cache["map"], ControlMap(tr))
        self._cache = cache
        nadj = self.n_read if tr.integral_mode else 1
        if tr.method.engine == "compiled":
            if ("compiled", nadj) not in self._cache:
                self._cache["compiled", nadj] = CompiledEngine(self.map.step, nadj)
            self.engine = self._cache["compiled", nadj]
        else:
            self.engine = LoopEngine(self.map.step, self.R, nadj)
        self._graph: Any = None

    def _forward(self, Z: np.ndarray) -> list[Run]:
        """One engine run per row of Z."""
        runs = []
        for z in Z:
            C = self.controls.values(z)
            Y, O, done = self.engine.forward(self.map.y0, C, self.stop_row)
            runs.append(Run(Y=Y, O=O, C=C, done=done))
        return runs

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
        run = self._run(z)
        cr = self._crossing(run)
        if cr is None:
            return (float("nan"), np.full(nc, np.nan), np.full(nz, np.nan),
                    np.full((nc, nz), np.nan))
        k, s = cr
        J, c_read = self._values(self._read(run, k, s))
        Cbar = self.engine.reverse(run.Y, run.C, self._seeds(run.O, k, s))
        G = self.controls.vjp(z, Cbar)  # (nz, n_read)
        Jc = np.zeros((nc, nz))
        Jc[: self.n_read - 1] = G[:, 1:].T
        if tr.n_order:
            Jc[nc - tr.n_order:, : tr.params.n_params] = tr.params.ordering()
        return float(J), self._constraints(z, c_read, run.O), G[:, 0].copy(), Jc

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
        V = np.zeros((rec.shape[0], self.map.no))  # the recorded rows, read as in evaluate
        if self.stop_row >= 0:
            g0, g1 = rec[:, 0, 0], rec[:, 1, 0]
            with np.errstate(all="ignore"):
                s = g0 / (g0 - g1)
            V[:, list(rec_rows)] = rec[:, 0] + s[:, None] * (rec[:, 1] - rec[:, 0])
        else:  # the final grid point
            V[:, list(rec_rows)] = rec[:, 1]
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
