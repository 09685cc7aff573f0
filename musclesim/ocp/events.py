"""Shooting maps whose final time is an event (:class:`~musclesim.ocp.problem.EventTime`).

The grid of Eq. 22 spans the fixed horizon [0, T]. After the forward integration the event
signal ``g(t, x, u, f(t, x, u))`` is evaluated at every grid point; the event step k is the first
one in which g changes sign ("falling": g_{k-1} > 0 >= g_k; "rising": g_{k-1} < 0 <= g_k), and the
crossing is interpolated linearly inside it,

    s = g_{k-1} / (g_{k-1} - g_k),   y_e = y_{k-1} + s (y_k - y_{k-1}),
    t_e = t_{k-1} + s (t_k - t_{k-1}),

for the whole augmented state y (Eqs. 7-15: the states, the running-cost state x_{n+1} of Eq. 9
and the path-constraint integrals of Eq. 13), so the running cost and the path integrals stop at
the event. J (Eq. 16) and the terminal constraints (Eqs. 19, 20) are evaluated at (t_e, x_e);
the integral path constraints are ``x_{n+i}(t_e) - epsilon <= 0`` (Eq. 15). No step-size-dependent
event logic is used: for a fixed k these are smooth functions of z, and they are continuous when
the crossing moves into the neighbouring step (y_e is then the grid state at the shared point).

Exact gradients (casadi backend, ``gradient="exact"``): the event step is selected numerically
and enters the graph as two one-hot vectors e_{k-1}, e_k (constant parameters), so that
algorithmic differentiation of ``J(y_e(z), t_e(z))`` yields the full chain rule, including the
dependence of the fraction s on the signal values, ds/dg_{k-1} = -g_k / (g_{k-1} - g_k)^2 and
ds/dg_k = g_{k-1} / (g_{k-1} - g_k)^2 (the seeds of ``tasks/liftoff.py``, generated here).

A parameter vector whose trajectory does not cross on the grid is a failed evaluation
(``ok = False``): the step-size safeguard (:mod:`musclesim.ocp.nlp`) reports it to the optimiser
as far worse than the current iterate, so the line search shortens the step, and finite
differences reverse (or zero) such a perturbation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.casadi_shooting import CasadiShooting, _col
from musclesim.ocp.controls import NodalControls
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import Problem
from musclesim.ocp.shooting import EvalBatch, NumpyShooting, _Columns, _vec, grid_controls, grid_tau
from musclesim.ocp.transcription import Transcription


def check_event_method(problem: Problem, method: ParameterOptimization) -> None:
    """Reject the method settings that the event shooting does not support (yet)."""
    if problem.event is None:
        return
    if method.path_constraints != "integral":
        raise MusclesimError(
            f"Problem '{problem.name}': an EventTime final time needs "
            f"path_constraints='integral' (Eqs. 12-15, stopped at the event); 'nodes' would "
            f"need a varying number of sampled rows"
        )
    if method.nlp == "ipopt":
        raise MusclesimError(
            f"Problem '{problem.name}': nlp='ipopt' is not available with an EventTime final "
            f"time (the event step is chosen numerically); use 'slsqp' or 'trust-constr'"
        )


def first_crossing(sig: np.ndarray, direction: str) -> tuple[np.ndarray, np.ndarray]:
    """First zero crossing of each column of ``sig`` (N + 1, B) on the grid.

    Returns (k, s): the grid point k (1..N) that ends the crossing step, -1 where the column
    does not cross, and the fraction s in [0, 1] of the step at which the linear interpolant
    of the signal is zero (NaN where there is no crossing). Non-finite values never cross.
    """
    g = np.asarray(sig, float)
    g = g if direction == "falling" else -g
    with np.errstate(invalid="ignore"):
        hit = (g[:-1] > 0) & (g[1:] <= 0)
    found = hit.any(axis=0)
    k = np.where(found, np.argmax(hit, axis=0) + 1, -1)
    s = np.full(g.shape[1], np.nan)
    cols = np.flatnonzero(found)
    if cols.size:
        g0, g1 = g[k[cols] - 1, cols], g[k[cols], cols]
        s[cols] = g0 / (g0 - g1)
    return k, s


def _no_crossing(problem: Problem) -> str:
    ev = problem.event
    assert ev is not None
    return (f"no {ev.direction} zero crossing of the event signal '{ev.name}' on the grid over "
            f"[0, {ev.horizon:g}] s (lengthen the horizon or start from controls that reach "
            f"the event)")


class NumpyEventShooting(NumpyShooting):
    """The shooting map of a numpy-backend problem with an :class:`EventTime` (module doc).

    Every grid state is kept, and the dynamics are evaluated once more at each grid point for
    the signal's ``xdot`` argument (N + 1 extra calls per batch).
    """

    def __init__(self, tr: Transcription) -> None:
        super().__init__(tr)
        ev = tr.problem.event
        assert ev is not None
        self._g = _Columns(ev.signal, None, 1)

    def grid(self, Z: np.ndarray) -> dict[str, np.ndarray]:
        """Augmented states (N + 1, n_aug, B), times (N + 1, B), controls (N + 1, m, B) and the
        event signal (N + 1, B) at every grid point of every row of Z."""
        tr = self.tr
        n = tr.problem.n
        Z = np.atleast_2d(np.asarray(Z, float))
        idx = np.arange(tr.n_grid_steps + 1)
        _, Y = self.integrate(Z, record=idx)
        t = tr.tf(Z)[None, :] * np.stack([grid_tau(tr, z) for z in Z], axis=1)
        U = grid_controls(tr, Z, idx)
        sig = np.full((idx.size, Z.shape[0]), np.nan)
        with np.errstate(all="ignore"):
            for j in idx:
                X = Y[j, :n]
                Xd = self._f(t[j], X, U[j])
                sig[j] = self._g(t[j], X, U[j], Xd)[0]
        return {"y": Y, "t": t, "u": U, "signal": sig}

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum (before the event) and success flag of every row of Z."""
        tr = self.tr
        p = tr.problem
        n, d = p.n, tr.dims
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        for fn in (self._f, self._L, self._S, self._C, self._g):
            if fn is not None:
                fn.error = None
        G = self.grid(Z)
        Y, t = G["y"], G["t"]
        k, s = first_crossing(G["signal"], p.event.direction)
        J = np.full(B, np.nan)
        c = np.full((B, tr.nc), np.nan)
        pmax = np.full(B, -np.inf)
        groups = tr.constraint_groups()
        errors: list[str | None] = [None] * B
        samples = tr.samples
        with np.errstate(all="ignore"):
            samp = []
            if self._S is not None:
                samp.append(np.stack([self._S(t[g], Y[g, :n]) for g in samples]))
            if self._C is not None:
                Ug = G["u"][samples]
                samp.append(np.stack([self._C(t[g], Y[g, :n], Ug[j])
                                      for j, g in enumerate(samples)]))
            for b in range(B):
                if k[b] < 0:
                    errors[b] = _no_crossing(p)
                    continue
                try:
                    kb, sb = int(k[b]), float(s[b])
                    ye = Y[kb - 1, :, b] + sb * (Y[kb, :, b] - Y[kb - 1, :, b])
                    te = float(t[kb - 1, b] + sb * (t[kb, b] - t[kb - 1, b]))
                    xe = ye[:n].copy()
                    Jb = ye[n] if p.running_cost is not None else 0.0
                    if p.terminal_cost is not None:
                        Jb = Jb + float(p.terminal_cost(te, xe))
                    if d.p:
                        c[b, groups["terminal_equality"]] = _vec(p.terminal_equality(te, xe), d.p)
                    if d.k:
                        c[b, groups["terminal_inequality"]] = _vec(
                            p.terminal_inequality(te, xe), d.k)
                    if tr.n_path:
                        off = n + (1 if p.running_cost is not None else 0)
                        c[b, groups["path"]] = ye[off:] - tr.method.path_epsilon
                    if tr.n_order:
                        c[b, groups["ordering"]] = tr.params.ordering() @ Z[b, : tr.params.n_params]
                    before = samples < kb
                    pm = [np.max(v[before, :, b]) for v in samp if np.any(before)]
                    if pm:
                        pmax[b] = max(pm)
                    J[b] = Jb
                except Exception as exc:  # noqa: BLE001 - a failed evaluation, never raised
                    errors[b] = f"{type(exc).__name__}: {exc}"
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
        first = next((fn.error for fn in (self._f, self._L, self._S, self._C, self._g)
                      if fn is not None and fn.error), None)
        for b in range(B):
            if not ok[b] and errors[b] is None:
                errors[b] = first or "non-finite value before the event"
        return EvalBatch(J=J, c=c, path_max=pmax, ok=ok, errors=errors)

    def event_time(self, z: np.ndarray) -> float:
        """The event time t_e of one z (NaN when there is no crossing)."""
        G = self.grid(np.asarray(z, float)[None, :])
        k, s = first_crossing(G["signal"], self.tr.problem.event.direction)
        if k[0] < 0:
            return float("nan")
        t = G["t"][:, 0]
        return float(t[k[0] - 1] + s[0] * (t[k[0]] - t[k[0] - 1]))


class CasadiEventShooting(CasadiShooting):
    """The compiled shooting map of a casadi-backend problem with an :class:`EventTime`.

    ``grid_fun``: z -> (signal (1, N + 1), y (n_aug, N + 1), t (1, N + 1), sampled path values);
    ``post``: (y_{k-1}, y_k, g_{k-1}, g_k, t_{k-1}, t_k) -> (J, c without the ordering rows), the
    interpolation at the crossing; ``event_fun``: (z, e_{k-1}, e_k) -> (J, c) and its
    derivatives, for the exact gradient (module docstring).
    """

    def _build(self) -> None:
        import casadi as ca

        tr, p = self.tr, self.tr.problem
        n, m = p.n, p.m
        N = tr.steps_per_arc
        ev = p.event
        assert ev is not None
        z, T, A, tau_grid, Ygrid = self._grid_graph()
        ncol = tr.n_grid_steps + 1
        tg = T * tau_grid
        idx = np.arange(ncol)
        if isinstance(tr.params, NodalControls):
            Ug = (ca.DM(tr.params.grid_weights(N)) @ A).T
        else:
            arc = np.minimum(idx // N, tr.arcs - 1)
            Ug = ca.DM(tr.params.arc_levels()[arc].T)
        ts, xs, us = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u", m)
        xdot = _col(p.dynamics(ts, xs, us))
        gexpr = _col(ev.signal(ts, xs, us, xdot))
        if gexpr.numel() != 1:
            raise MusclesimError(f"Problem '{p.name}': the event signal must be a scalar, got "
                                 f"{gexpr.numel()} values")
        gF = ca.Function("event_signal", [ts, xs, us], [gexpr])
        sig = gF.map(ncol)(tg, Ygrid[:n, :], Ug)
        samples = [int(g) for g in tr.samples]
        sampled = []
        if tr.dims.r:
            Sf = self._point_function(p.path_state_inequality, with_u=False)
            sampled.append(Sf.map(len(samples))(tg[0, samples], Ygrid[:n, samples]))
        if tr.dims.q:
            Cf = self._point_function(p.path_control_inequality, with_u=True)
            sampled.append(Cf.map(len(samples))(tg[0, samples], Ygrid[:n, samples],
                                                 Ug[:, samples]))
        P = ca.vertcat(*sampled) if sampled else ca.MX(0, len(samples))
        self.grid_fun = ca.Function("event_grid", [z], [sig, Ygrid, tg, P])
        self.traj_fun = ca.Function("trajectory", [z], [Ygrid])
        self.post = self._post_function()
        wa, wb = ca.MX.sym("wa", ncol), ca.MX.sym("wb", ncol)
        Je, ce = self.post(Ygrid @ wa, Ygrid @ wb, sig @ wa, sig @ wb, tg @ wa, tg @ wb)
        parts = [ce]
        if tr.n_order:
            parts.append(ca.DM(tr.params.ordering()) @ z[: tr.params.n_params])
        c = ca.vertcat(*parts)
        self._z, self._J, self._c, self._w = z, Je, c, (wa, wb)
        self.event_fun = ca.Function("event_shoot", [z, wa, wb], [Je, c])
        self._ncol = ncol

    def _post_function(self):
        """The interpolation at the crossing and the terminal terms there, as an SX Function."""
        import casadi as ca

        tr, p = self.tr, self.tr.problem
        n = p.n
        ya, yb = ca.SX.sym("ya", tr.n_aug), ca.SX.sym("yb", tr.n_aug)
        ga, gb, ta, tb = (ca.SX.sym(s) for s in ("ga", "gb", "ta", "tb"))
        s = ga / (ga - gb)
        ye = ya + s * (yb - ya)
        te = ta + s * (tb - ta)
        xe = ye[:n]
        J = ca.SX(0.0)
        if p.running_cost is not None:
            J = J + ye[n]
        if p.terminal_cost is not None:
            J = J + _col(p.terminal_cost(te, xe))
        parts = []
        if tr.dims.p:
            parts.append(_col(p.terminal_equality(te, xe)))
        if tr.dims.k:
            parts.append(_col(p.terminal_inequality(te, xe)))
        if tr.n_path:
            off = n + (1 if p.running_cost is not None else 0)
            parts.append(ye[off:] - tr.method.path_epsilon)
        c = ca.vertcat(*parts) if parts else ca.SX(0, 1)
        return ca.Function("event_post", [ya, yb, ga, gb, ta, tb], [J, c])

    def _grid_values(self, Z: np.ndarray) -> tuple[np.ndarray, ...]:
        """signal (ncol, B), y (ncol, n_aug, B), t (ncol, B), sampled path (ns, nP, B)."""
        B = Z.shape[0]
        ncol, na = self._ncol, self.tr.n_aug
        if B == 1:
            out = self.grid_fun(Z[0])
        else:
            if B not in self._maps:
                self._maps[B] = self.grid_fun.map(B)
            out = self._maps[B](Z.T)
        sig, Y, t, P = (np.asarray(v, float) for v in out)
        ns = int(self.tr.samples.size)
        return (sig.reshape(B, ncol).T, Y.reshape(na, B, ncol).transpose(2, 0, 1),
                t.reshape(B, ncol).T, P.reshape(P.shape[0], B, ns).transpose(2, 0, 1))

    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum (before the event) and success flag for every row of Z."""
        tr = self.tr
        Z = np.atleast_2d(np.asarray(Z, float))
        B, nc = Z.shape[0], tr.nc
        J, c = np.full(B, np.nan), np.full((B, nc), np.nan)
        pm = np.full(B, -np.inf)
        errors: list[str | None] = [None] * B
        try:
            sig, Y, t, P = self._grid_values(Z)
            k, s = first_crossing(sig, tr.problem.event.direction)
            groups = tr.constraint_groups()
            n_ev = nc - tr.n_order
            for b in np.flatnonzero(k > 0):
                kb = int(k[b])
                Jb, cb = self.post(Y[kb - 1, :, b], Y[kb, :, b], sig[kb - 1, b], sig[kb, b],
                                   t[kb - 1, b], t[kb, b])
                J[b] = float(Jb)
                c[b, :n_ev] = np.asarray(cb, float).reshape(-1)
                if tr.n_order:
                    c[b, groups["ordering"]] = tr.params.ordering() @ Z[b, : tr.params.n_params]
                before = tr.samples < kb
                if P.shape[1] and np.any(before):
                    pm[b] = float(np.max(P[before, :, b]))
            for b in np.flatnonzero(k < 0):
                errors[b] = _no_crossing(tr.problem)
        except Exception as exc:  # noqa: BLE001 - a failed evaluation, never raised
            J[:] = np.nan
            errors = [f"{type(exc).__name__}: {exc}"] * B
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
        errors = [None if o else (e or "non-finite value before the event")
                  for o, e in zip(ok, errors, strict=True)]
        return EvalBatch(J=J, c=c, path_max=pm, ok=ok, errors=errors)

    def _weights(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        sig, _, _, _ = self._grid_values(np.asarray(z, float)[None, :])
        k, _ = first_crossing(sig, self.tr.problem.event.direction)
        if k[0] < 0:
            return None
        wa, wb = np.zeros(self._ncol), np.zeros(self._ncol)
        wa[k[0] - 1] = 1.0
        wb[k[0]] = 1.0
        return wa, wb

    def exact(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """J, c, dJ/dz and dc/dz by algorithmic differentiation through the crossing (NaN when
        z does not reach the event)."""
        import casadi as ca

        nz, nc = self.tr.nz, self.tr.nc
        w = self._weights(z)
        if w is None:
            return (float("nan"), np.full(nc, np.nan), np.full(nz, np.nan),
                    np.full((nc, nz), np.nan))
        if self._jac is None:
            wa, wb = self._w
            self._jac = ca.Function("event_jac", [self._z, wa, wb],
                                    [self._J, self._c, ca.gradient(self._J, self._z),
                                     ca.jacobian(self._c, self._z)])
        J, c, g, Jc = self._jac(np.asarray(z, float), *w)
        return (float(J), np.asarray(c, float).reshape(nc),
                np.asarray(g, float).reshape(nz), np.asarray(Jc, float).reshape(nc, nz))

    def event_time(self, z: np.ndarray) -> float:
        """The event time t_e of one z (NaN when there is no crossing)."""
        sig, _, t, _ = self._grid_values(np.asarray(z, float)[None, :])
        k, s = first_crossing(sig, self.tr.problem.event.direction)
        if k[0] < 0:
            return float("nan")
        return float(t[k[0] - 1, 0] + s[0] * (t[k[0], 0] - t[k[0] - 1, 0]))

    def symbolic(self) -> Any:
        raise MusclesimError("an EventTime problem has no single symbolic NLP graph (the event "
                             "step is chosen numerically); use nlp='slsqp' or 'trust-constr'")
