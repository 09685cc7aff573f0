"""The shooting map z -> (J, c) built once as a casadi graph (backend="casadi").

One integration step (the scheme applied to the augmented right-hand side t_f F(y, u, tau) of
Eq. 22, Eqs. 7 and 13 included) is an SX Function; ``mapaccum`` repeats it over the fixed steps
of each arc, so the graph's size does not grow with the number of steps. Controls at the stage
times are ``W @ A`` with the precomputed weight matrix W (:mod:`musclesim.ocp.controls`) and the
nodal values A taken from z. The resulting Function is evaluated by casadi's virtual machine;
batches of z (finite-difference perturbations) go through ``Function.map``; exact gradients
(``gradient="exact"``) come from algorithmic differentiation of the same graph.

Problem callables receive casadi SX symbols (x as an (n, 1) column, u as (m, 1), t scalar) and
must return casadi expressions, lists of them, or numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.controls import NodalControls
from musclesim.ocp.problem import Problem
from musclesim.ocp.schemes import casadi_namespace
from musclesim.ocp.shooting import EvalBatch, grid_controls, grid_tau
from musclesim.ocp.transcription import Dims, Transcription


def _col(value: Any):
    import casadi as ca

    if isinstance(value, (list, tuple)):
        return ca.vertcat(*value) if value else ca.SX(0, 1)
    if isinstance(value, (int, float, np.ndarray)):
        return ca.SX(ca.DM(np.asarray(value, float).reshape(-1, 1)))
    out = value
    if out.shape[1] != 1:
        out = ca.reshape(out, out.numel(), 1)
    return out


def probe_dims_casadi(problem: Problem) -> Dims:
    """Sizes p, k, r, q by calling the functions on casadi symbols."""
    import casadi as ca

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", problem.n)
    u = ca.SX.sym("u", problem.m)

    def size(fn, *args) -> int:
        return 0 if fn is None else int(_col(fn(*args)).numel())

    try:
        nx = size(problem.dynamics, t, x, u)
    except Exception as exc:  # noqa: BLE001
        raise MusclesimError(
            f"Problem '{problem.name}': backend='casadi' calls dynamics(t, x, u) with casadi "
            f"symbols, which failed ({type(exc).__name__}: {exc}); write it with casadi "
            f"operations (ca.vertcat, ca.sin, ...)"
        ) from exc
    if nx != problem.n:
        raise MusclesimError(f"Problem '{problem.name}': dynamics returned {nx} derivatives for "
                             f"{problem.n} states")
    return Dims(p=size(problem.terminal_equality, t, x), k=size(problem.terminal_inequality, t, x),
                r=size(problem.path_state_inequality, t, x),
                q=size(problem.path_control_inequality, t, x, u))


class CasadiShooting:
    """Compiled shooting map of a casadi-backend problem (see module docstring)."""

    backend = "casadi"

    def __init__(self, tr: Transcription) -> None:
        self.tr = tr
        self._maps: dict[int, Any] = {}
        self._jac = None
        self._build()

    # ------------------------------------------------------------------ graph
    def _step_function(self):
        import casadi as ca

        tr, p = self.tr, self.tr.problem
        n, m = p.n, p.m
        S = len(tr.scheme.stage_fractions)
        y = ca.SX.sym("y", tr.n_aug)
        tau = ca.SX.sym("tau")
        h = ca.SX.sym("h")
        tf = ca.SX.sym("tf")
        us = ca.SX.sym("us", m * S)

        def rhs(tau_, y_, u_):
            t = tf * tau_
            x = y_[:n]
            parts = [_col(p.dynamics(t, x, u_))]
            if p.running_cost is not None:
                parts.append(_col(p.running_cost(t, x, u_)))
            if tr.integral_mode and tr.dims.r:
                parts.append(ca.fmin(-_col(p.path_state_inequality(t, x)), 0) ** 2)
            if tr.integral_mode and tr.dims.q:
                parts.append(ca.fmin(-_col(p.path_control_inequality(t, x, u_)), 0) ** 2)
            return tf * ca.vertcat(*parts)

        u_st = [us[s * m:(s + 1) * m] for s in range(S)]
        y_next = tr.scheme.step(rhs, tau, y, u_st, h, casadi_namespace())
        from musclesim.ocp.jit import jit_options

        opts = jit_options() if tr.method.compile else {}
        return ca.Function("step", [y, tau, h, tf, us], [y_next], {**opts, "cse": True})

    def _grid_graph(self):
        """(z, tf, A, tau_grid, Ygrid): the parameter symbol, t_f (or the horizon), the nodal
        values (w, m) (None for switching controls), the normalised grid times (1, N + 1) and
        the augmented states at every grid point (n_aug, N + 1), as MX (Eq. 22)."""
        import casadi as ca

        tr, p = self.tr, self.tr.problem
        n, m = p.n, p.m
        N = tr.steps_per_arc
        S = len(tr.scheme.stage_fractions)
        step = self._step_function()
        acc = step.mapaccum("steps", N)
        z = ca.MX.sym("z", tr.nz)
        npar = tr.params.n_params
        tf = z[tr.nz - 1] if tr.time_parameter else ca.MX(float(tr.tf(np.zeros(tr.nz))))
        y0 = ca.DM(np.concatenate([p.x0, np.zeros(tr.n_aug - n)]))
        idx_steps = ca.DM(np.arange(N)[None, :])
        if isinstance(tr.params, NodalControls):
            w = tr.params.nodes
            A = ca.reshape(z[:npar], w, m)
            W = ca.DM(tr.params.stage_weights(N, tr.scheme.stage_fractions))
            U = ca.reshape((W @ A).T, m * S, N)
            Y = acc(y0, idx_steps / N, ca.DM.ones(1, N) / N, ca.repmat(tf, 1, N), U)
            columns = [Y]
            tau_grid = ca.DM(np.arange(N + 1)[None, :] / N)
        else:
            levels = tr.params.arc_levels()
            edges = ca.vertcat(0, z[:npar], 1)
            yprev = y0
            columns, taus = [], []
            for a in range(tr.arcs):
                h = (edges[a + 1] - edges[a]) / N
                tau_row = edges[a] + h * idx_steps
                ust = ca.DM(np.tile(levels[a], S)[:, None])
                Ya = acc(yprev, tau_row, ca.repmat(h, 1, N), ca.repmat(tf, 1, N),
                         ca.repmat(ust, 1, N))
                columns.append(Ya)
                taus.append(tau_row)
                yprev = Ya[:, N - 1]
            tau_grid = ca.horzcat(*taus, ca.DM(1.0))
        Ygrid = ca.horzcat(y0, *columns)
        return z, tf, (A if isinstance(tr.params, NodalControls) else None), tau_grid, Ygrid

    def _build(self) -> None:
        import casadi as ca

        tr, p = self.tr, self.tr.problem
        n = p.n
        N = tr.steps_per_arc
        npar = tr.params.n_params
        z, tf, A, tau_grid, Ygrid = self._grid_graph()
        yf = Ygrid[:, Ygrid.shape[1] - 1]
        J, parts = self.terminal_terms(yf, tf)
        samples = tr.samples
        ns = int(samples.size)
        Xs = Ygrid[:n, list(map(int, samples))] if ns else None
        ts = tf * tau_grid[0, list(map(int, samples))] if ns else None
        sampled = []
        if tr.dims.r:
            Sf = self._point_function(p.path_state_inequality, with_u=False)
            sampled.append(Sf.map(ns)(ts, Xs))
        if tr.dims.q:
            Cf = self._point_function(p.path_control_inequality, with_u=True)
            if isinstance(tr.params, NodalControls):
                Wg = ca.DM(tr.params.grid_weights(N)[samples])
                Us = (Wg @ A).T
            else:
                arc = np.minimum(samples // N, tr.arcs - 1)
                Us = ca.DM(tr.params.arc_levels()[arc].T)
            sampled.append(Cf.map(ns)(ts, Xs, Us))
        if tr.n_path:
            if tr.integral_mode:
                off = n + (1 if p.running_cost is not None else 0)
                parts.append(yf[off:] - tr.method.path_epsilon)
            else:
                parts.extend(ca.reshape(v, v.numel(), 1) for v in sampled)
        if tr.n_order:
            parts.append(ca.DM(tr.params.ordering()) @ z[:npar])
        c = ca.vertcat(*parts) if parts else ca.MX(0, 1)
        if sampled:
            allv = ca.vertcat(*[ca.reshape(v, v.numel(), 1) for v in sampled])
            pmax = ca.mmax(allv)
        else:
            pmax = ca.MX(-np.inf)
        self._z, self._J, self._c = z, J, c
        self.fun = ca.Function("shoot", [z], [J, c, pmax])
        self.traj_fun = ca.Function("trajectory", [z], [Ygrid])

    def terminal_terms(self, yf, tf):
        """J (Eqs. 9 and 16) and the terminal constraint rows (Eqs. 19, 20) at the end state yf.

        Returns (J, parts): parts lists the equality rows, then the inequality rows, as MX.
        """
        import casadi as ca

        p = self.tr.problem
        n = p.n
        xf = yf[:n]
        J = ca.MX(0.0)
        if p.running_cost is not None:
            J = J + yf[n]
        if p.terminal_cost is not None:
            J = J + self._mx_call(p.terminal_cost, tf, xf)
        parts = []
        if self.tr.dims.p:
            parts.append(self._mx_call(p.terminal_equality, tf, xf))
        if self.tr.dims.k:
            parts.append(self._mx_call(p.terminal_inequality, tf, xf))
        return J, parts

    def _mx_call(self, fn, tf, xf):
        """Evaluate a terminal function on MX by wrapping it in an SX Function first."""
        import casadi as ca

        t = ca.SX.sym("t")
        x = ca.SX.sym("x", self.tr.problem.n)
        F = ca.Function("terminal", [t, x], [_col(fn(t, x))])
        return F(tf, xf)

    def _point_function(self, fn, *, with_u: bool):
        import casadi as ca

        p = self.tr.problem
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", p.n)
        if with_u:
            u = ca.SX.sym("u", p.m)
            return ca.Function("C", [t, x, u], [_col(fn(t, x, u))])
        return ca.Function("S", [t, x], [_col(fn(t, x))])

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, Z: np.ndarray) -> EvalBatch:
        """J, c, sampled path maximum and success flag for every row of Z."""
        Z = np.atleast_2d(np.asarray(Z, float))
        B = Z.shape[0]
        nc = self.tr.nc
        try:
            if B == 1:
                J, c, pm = self.fun(Z[0])
            else:
                if B not in self._maps:
                    self._maps[B] = self.fun.map(B)
                J, c, pm = self._maps[B](Z.T)
            J = np.asarray(J, float).reshape(B)
            c = np.asarray(c, float).reshape(nc, B).T if nc else np.zeros((B, 0))
            pm = np.asarray(pm, float).reshape(B)
            err = None
        except Exception as exc:  # noqa: BLE001
            J, c, pm = np.full(B, np.nan), np.full((B, nc), np.nan), np.full(B, np.nan)
            err = f"{type(exc).__name__}: {exc}"
        ok = np.isfinite(J) & np.all(np.isfinite(c), axis=1)
        errors = [None if o else (err or "non-finite value in the forward integration")
                  for o in ok]
        return EvalBatch(J=J, c=c, path_max=pm, ok=ok, errors=errors)

    def exact(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """J, c, dJ/dz and dc/dz by algorithmic differentiation of the graph."""
        import casadi as ca

        if self._jac is None:
            self._jac = ca.Function("shoot_jac", [self._z],
                                    [self._J, self._c, ca.gradient(self._J, self._z),
                                     ca.jacobian(self._c, self._z)])
        J, c, g, Jc = self._jac(np.asarray(z, float))
        nz, nc = self.tr.nz, self.tr.nc
        return (float(J), np.asarray(c, float).reshape(nc),
                np.asarray(g, float).reshape(nz), np.asarray(Jc, float).reshape(nc, nz))

    def trajectory(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """Grid times, augmented states and controls of one z."""
        tr = self.tr
        z = np.asarray(z, float)
        Y = np.asarray(self.traj_fun(z), float)
        idx = np.arange(tr.n_grid_steps + 1)
        tf = float(tr.tf(z))
        return {"t": tf * grid_tau(tr, z), "y": Y.T,
                "u": grid_controls(tr, z[None, :], idx)[:, :, 0], "tf": np.array(tf)}

    # ------------------------------------------------------------------ NLP graph
    def symbolic(self):
        """(z, J, c) as MX expressions, for building an nlpsol."""
        return self._z, self._J, self._c
