"""Event-terminated final time (:class:`~musclesim.ocp.problem.EventTime`): the shared rules and
the numpy-backend shooting map (the casadi backend reads the same rule off the step map's
outputs, :mod:`musclesim.ocp.step_shooting`).

The grid of Eq. 22 spans the fixed horizon [0, T]. After the forward integration the event
signal ``g(t, x, u, f(t, x, u))`` is evaluated at every grid point; the event step k is the first
one in which g changes sign ("falling": g_{k-1} > 0 >= g_k; "rising": g_{k-1} < 0 <= g_k), and the
crossing is interpolated linearly inside it, s = g_{k-1} / (g_{k-1} - g_k),
t_e = t_{k-1} + s (t_k - t_{k-1}). Every quantity read at the event is the same interpolation of
its values at the two grid points: the augmented state y (Eqs. 7-15: the running-cost state
x_{n+1} of Eq. 9 and the path-constraint integrals of Eq. 13, which so stop at the event), and
the terminal cost phi (Eq. 6) and terminal constraints (Eqs. 19, 20),
phi_e = phi(t_{k-1}, x_{k-1}) + s (phi(t_k, x_k) - phi(t_{k-1}, x_{k-1})). No step-size-dependent
event logic is used: for a fixed k these are smooth functions of z, and they are continuous when
the crossing moves into the neighbouring step.

A parameter vector whose trajectory does not cross on the grid is a failed evaluation
(``ok = False``): the step-size safeguard (:mod:`musclesim.ocp.nlp`) reports it to the optimiser
as far worse than the current iterate, so the line search shortens the step, and finite
differences reverse (or zero) such a perturbation.
"""

from __future__ import annotations

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.integrate.events import first_crossing
from musclesim.ocp.layout import ShootingLayout
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import Problem
from musclesim.ocp.shooting import EvalBatch, NumpyShooting, _Columns, _vec, grid_controls, grid_tau


def check_event_method(problem: Problem, method: ParameterOptimization) -> None:
    """Reject the method settings that the event shooting does not support (yet)."""
    if problem.event is None:
        return
    if method.path_constraints == "nodes":
        raise MusclesimError(
            f"Problem '{problem.name}': an EventTime final time needs "
            f"integral path constraints (Eqs. 12-15, stopped at the event); 'nodes' would "
            f"need a varying number of sampled rows"
        )
    if method.nlp == "ipopt":
        raise MusclesimError(
            f"Problem '{problem.name}': nlp='ipopt' is not available with an EventTime final "
            f"time (the event step is chosen numerically); use 'slsqp' or 'trust-constr'"
        )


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

    def __init__(self, tr: ShootingLayout) -> None:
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
                    ya, yb = Y[kb - 1, :, b], Y[kb, :, b]
                    ta, tb = float(t[kb - 1, b]), float(t[kb, b])

                    def at_event(fn, size, ya=ya, yb=yb, ta=ta, tb=tb, sb=sb):
                        """fn at the two grid points around the crossing, interpolated."""
                        fa = _vec(fn(ta, ya[:n].copy()), size)
                        return fa + sb * (_vec(fn(tb, yb[:n].copy()), size) - fa)

                    ye = ya + sb * (yb - ya)
                    Jb = ye[n] if p.running_cost is not None else 0.0
                    if p.terminal_cost is not None:
                        Jb = Jb + float(at_event(p.terminal_cost, 1)[0])
                    if d.p:
                        c[b, groups["terminal_equality"]] = at_event(p.terminal_equality, d.p)
                    if d.k:
                        c[b, groups["terminal_inequality"]] = at_event(p.terminal_inequality,
                                                                       d.k)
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
