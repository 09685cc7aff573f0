"""The one step contract of every engine: ``(y_k, c_k) -> (y_{k+1}, o_k)`` and the control map.

A casadi-backend problem (Eqs. 1-6) under a method (Fig. 1) becomes, on the fixed grid of Eq. 22,
the loop ``y_{k+1}, o_k = step(y_k, c_k)``, k = 0 .. N, where

* ``y`` is the augmented state (Eqs. 7-15): the states x, then the running-cost state x_{n+1}
  (Eq. 9) when there is a running cost, then the path-constraint integrals x_{n+i} (Eq. 13: one
  per path row, or one for their sum in ``path_constraints="summed"``);
* ``c_k = [t_k, h_k, u(t_k + c_1 h_k), ..., u(t_k + c_S h_k)]`` the time, the step length and the
  controls at the scheme's stage fractions (:mod:`musclesim.integrate.schemes`), all given by the
  *control map* z -> C (:class:`ControlMap`, with its adjoint and its sparse columns); the last
  row k = N has ``h_N = 0``: a zero-length step, so that the outputs of the final grid point
  come out of the same loop;
* ``o_k`` the outputs at the step's *start* (t_k, y_k): ``rows["signal"]`` the event signal of
  an :class:`~musclesim.ocp.problem.EventTime` (negated for "rising" events, so that every
  crossing is a fall through zero), evaluated with ``xdot = f(t_k, x_k, u(t_k))``, the rate the
  scheme evaluates anyway (casadi's common-subexpression elimination merges the two);
  ``rows["cost"]`` the terminal cost phi(t_k, x_k) (Eq. 6); ``rows["equality"]`` and
  ``rows["inequality"]`` the terminal constraints (Eqs. 19, 20); ``rows["aug"]`` the augmented
  states y_k[n:]; ``rows["path"]`` the path rows S and C themselves (Eqs. 4, 5; the safeguard's
  samples and the ``"nodes"`` mode).

The path-constraint integrals (Eq. 13) are accumulated by the left rectangle rule at the grid
points, x_{n+i}(t_{k+1}) = x_{n+i}(t_k) + h_k min²(−S_i(t_k, x_k), 0) (on both backends): the
integrand is only C¹ and, at a solution, bounded by ε, so the scheme's order buys nothing, and
the rule needs the path rows only at the step's start, where the rates are known (rows that use
accelerations, such as a ground force, cost no second evaluation). The running cost (Eq. 7) is
integrated by the scheme with the states.

Every quantity of J and c is then a linear interpolation of two output rows: at the event
crossing (grid points k-1, k, fraction s of the step), or at the final grid point N (s = 1).
Engines (:mod:`musclesim.ocp.engines`) run this one map: the casadi virtual machine, compiled C
forward and reverse sweeps, and SIMD-lane forward differences; they know no task. A numpy-backend
problem has the same contract, rows and control map on batches of columns
(:mod:`musclesim.ocp.numpy_stepmap`), and one reader (:mod:`musclesim.ocp.shooting`) reads both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.integrate.schemes import casadi_namespace
from musclesim.ocp.controls import NodalControls, PulseControls, SwitchingControls
from musclesim.ocp.layout import Dims, ShootingLayout
from musclesim.ocp.problem import Problem


def _col(value: Any):
    """A casadi column from an expression, a list of expressions or numbers."""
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


@dataclass(frozen=True)
class StepMap:
    """The step Function and the layout of its outputs (module docstring).

    ``step``: casadi SX Function (y (ny), c (nc)) -> (y_next (ny), o (no)); ``rows``: slices of
    o by name ("signal", "cost", "equality", "inequality", "aug", "path"); ``y0``: the initial
    augmented state (Eqs. 2, 8, 14).
    """

    step: Any
    rows: dict[str, slice]
    y0: np.ndarray
    ny: int
    nc: int
    no: int


def build_step_map(tr: ShootingLayout) -> StepMap:
    """The step map of a casadi-backend transcription (module docstring)."""
    import casadi as ca

    p = tr.problem
    n, m = p.n, p.m
    S = len(tr.scheme.stage_fractions)
    y = ca.SX.sym("y", tr.n_aug)
    c = ca.SX.sym("c", 2 + S * m)
    t, h = c[0], c[1]
    us = [c[2 + s * m: 2 + (s + 1) * m] for s in range(S)]
    summed = tr.method.path_constraints == "summed"

    def path_rows(t_, x_, u_):
        parts = []
        if tr.dims.r:
            parts.append(_col(p.path_state_inequality(t_, x_)))
        if tr.dims.q:
            parts.append(_col(p.path_control_inequality(t_, x_, u_)))
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def rhs(t_, y_, u_):
        x_ = y_[:n]
        parts = [_col(p.dynamics(t_, x_, u_))]
        if p.running_cost is not None:
            parts.append(_col(p.running_cost(t_, x_, u_)))
        return ca.vertcat(*parts)

    ns = n + (1 if p.running_cost is not None else 0)  # integrated by the scheme
    x = y[:n]
    rows0 = path_rows(t, x, us[0])  # the path rows at the step's start: outputs and Eq. 13
    parts = [tr.scheme.step(rhs, t, y[:ns], us, h, casadi_namespace())]
    if tr.integral_mode and tr.n_path:
        # Eq. 13 by the left rectangle rule at the grid points (module docstring)
        viol = ca.fmin(-rows0, 0) ** 2
        parts.append(y[ns:] + h * (ca.sum1(viol) if summed else viol))
    y_next = ca.vertcat(*parts)
    out, rows = [], {}

    def add(name: str, expr) -> None:
        start = sum(int(e.numel()) for e in out)
        out.append(expr)
        rows[name] = slice(start, start + int(expr.numel()))

    ev = p.event
    if ev is not None:
        xdot = _col(p.dynamics(t, x, us[0]))
        g = _col(ev.signal(t, x, us[0], xdot))
        if g.numel() != 1:
            raise MusclesimError(f"Problem '{p.name}': the event signal must be a scalar, got "
                                 f"{g.numel()} values")
        add("signal", g if ev.direction == "falling" else -g)
    add("cost", _col(p.terminal_cost(t, x)) if p.terminal_cost is not None else ca.SX(1, 1))
    if tr.dims.p:
        add("equality", _col(p.terminal_equality(t, x)))
    if tr.dims.k:
        add("inequality", _col(p.terminal_inequality(t, x)))
    add("aug", y[n:])
    add("path", rows0)
    o = ca.densify(ca.vertcat(*out))  # dense: engines address rows by position
    from musclesim.ocp.jit import jit_options

    opts = jit_options() if tr.method.compile and tr.method.engine == "loop" else {}
    # cse: common subexpressions merged (the signal's xdot is the scheme's first rate; a model
    # twin repeats sin/cos of the joint angles in every frame)
    step = ca.Function(f"step_{_slug(p.name)}", [y, c], [ca.densify(y_next), o],
                       {**opts, "cse": True})
    y0 = np.concatenate([np.asarray(p.x0, float), np.zeros(tr.n_aug - n)])
    return StepMap(step=step, rows=rows, y0=y0, ny=tr.n_aug, nc=2 + S * m,
                   no=int(o.numel()))


def _slug(name: str) -> str:
    return "_".join("".join(ch if ch.isalnum() else " " for ch in name).split())[:40] or "problem"


def mx_control_map(tr: ShootingLayout):
    """(z, C): C = [t_k; h_k; stage controls] ((nc, N + 1)) as a casadi MX of the variables z,
    for any parameterisation; :class:`ControlMap` uses it for switching and pulse times, the
    tests as the oracle of :func:`nodal_affine_map`."""
    import casadi as ca

    m = tr.problem.m
    fractions = np.asarray(tr.scheme.stage_fractions, float)
    S = fractions.size
    z = ca.MX.sym("z", tr.nz)
    T = z[tr.nz - 1] if tr.time_parameter else ca.MX(float(tr.tf(np.zeros(tr.nz))))
    npar = tr.params.n_params
    prm = tr.params
    if isinstance(prm, NodalControls):
        N = tr.steps_per_arc
        A = ca.reshape(z[:npar], prm.nodes, m)  # column j: control j's nodal values
        Ws = ca.DM(prm.stage_weights(N, tuple(fractions)))  # (N S, w)
        U = ca.reshape((Ws @ A).T, S * m, N)  # column k: stages of step k
        Ue = ca.repmat((ca.DM(prm.weights(np.array([1.0]))) @ A).T, S, 1)
        k = ca.DM(np.arange(N + 1)[None, :])
        tk = T * k / N
        hk = ca.horzcat(ca.repmat(T / N, 1, N), ca.MX(1, 1))
        return z, ca.vertcat(tk, hk, ca.horzcat(U, Ue))
    if isinstance(prm, SwitchingControls):
        N = tr.steps_per_arc
        levels = prm.arc_levels()
        edges = ca.vertcat(0, z[:npar], 1)
        cols_t, cols_h, cols_u = [], [], []
        i = ca.DM(np.arange(N)[None, :])
        for a in range(tr.arcs):
            h = (edges[a + 1] - edges[a]) / N
            cols_t.append(T * (edges[a] + h * i))
            cols_h.append(ca.repmat(T * h, 1, N))
            cols_u.append(ca.DM(np.tile(levels[a], S)[:, None]) @ ca.DM.ones(1, N))
        cols_t.append(T)
        cols_h.append(ca.MX(1, 1))
        cols_u.append(ca.DM(np.tile(levels[-1], S)[:, None]))
        return z, ca.vertcat(ca.horzcat(*cols_t), ca.horzcat(*cols_h), ca.horzcat(*cols_u))
    if isinstance(prm, PulseControls):
        N = tr.steps_per_arc
        k = ca.DM(np.arange(N)[None, :])
        rows = []
        for j in range(m):
            s1, s2 = z[2 * j] * N, z[2 * j + 1] * N  # in steps
            inside = ca.fmax(0, ca.fmin(k + 1, s2) - ca.fmax(k, s1))  # fraction of step k
            on, off = (prm.lower[j], prm.upper[j]) if prm.first_upper[j] else \
                (prm.upper[j], prm.lower[j])
            rows.append(off + (on - off) * inside)
        Ustep = ca.vertcat(*rows)  # (m, N): each step's average
        U = ca.repmat(Ustep, S, 1)
        Ue = U[:, N - 1]
        kk = ca.DM(np.arange(N + 1)[None, :])
        return z, ca.vertcat(T * kk / N, ca.horzcat(ca.repmat(T / N, 1, N), ca.MX(1, 1)),
                             ca.horzcat(U, Ue))
    raise MusclesimError(f"no control map for {type(prm).__name__}")  # pragma: no cover


def nodal_affine_map(tr: ShootingLayout):
    """(M, b) with vec(C^T) = M z + b for nodal controls (vec column-major over the (N + 1, nc)
    array C^T; M sparse CSC): the same map as :func:`mx_control_map`, from the weights directly.

    Rows of C: t_k = T k / N, h_k = T / N (0 at k = N), then stage s of control j at step k,
    u = sum_p W[k S + s, p] a_j[p] (the end value W(1) a_j at k = N); a_j = z[j w : (j + 1) w],
    T = z[-1] with a free final time (else a constant in b). Building it by casadi's MX
    Jacobian took 0.6 s per stage of the jump (4200 steps).
    """
    import scipy.sparse as sp

    prm = tr.params
    m, w, nz = tr.problem.m, int(prm.nodes), tr.nz
    fractions = np.asarray(tr.scheme.stage_fractions, float)
    S = fractions.size
    N = tr.steps_per_arc
    R = N + 1
    k = np.arange(R)
    b = np.zeros(R * (2 + S * m))
    rows, cols, vals = [], [], []
    scale_t = k / N  # t_k per unit T
    scale_h = np.r_[np.full(N, 1.0 / N), 0.0]
    if tr.time_parameter:
        for r, sc in ((0, scale_t), (1, scale_h)):
            nzk = np.flatnonzero(sc)
            rows.append(nzk + r * R)
            cols.append(np.full(nzk.size, nz - 1))
            vals.append(sc[nzk])
    else:
        T = float(tr.tf(np.zeros(nz)))
        b[:R] = T * scale_t
        b[R: 2 * R] = T * scale_h
    W = np.vstack([prm.stage_weights(N, tuple(fractions)), prm.weights(np.array([1.0]))])
    step, p = np.nonzero(W)  # W row i = k S + s for k < N; the last row: t = T
    kk = np.where(step < N * S, step // S, N)
    ss = np.where(step < N * S, step % S, -1)
    for j in range(m):
        for s in range(S):
            sel = (ss == s) | (ss == -1)
            r = 2 + s * m + j
            rows.append(kk[sel] + r * R)
            cols.append(j * w + p[sel])
            vals.append(W[step[sel], p[sel]])
    M = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(R * (2 + S * m), nz))
    M.sum_duplicates()
    M.eliminate_zeros()
    return M, b


class ControlMap:
    """z -> C ((N + 1, nc): the step inputs of every grid step, module docstring), its adjoint
    and the sparse columns of its Jacobian.

    Nodal controls with any final time are affine in z (u = W a, t_k = k T / N, h = T / N):
    their map is a sparse matrix built directly from the weights (:func:`nodal_affine_map`)
    and every call is a product. The others (switching and pulse times) are a casadi MX
    expression of z (:func:`mx_control_map`), evaluated and differentiated by casadi.
    """

    def __init__(self, tr: ShootingLayout) -> None:
        import casadi as ca

        self.tr = tr
        fractions = np.asarray(tr.scheme.stage_fractions, float)
        self.nc = 2 + fractions.size * tr.problem.m
        self.affine = isinstance(tr.params, NodalControls)
        if self.affine:
            self.rows = tr.steps_per_arc + 1
            self._M, self._b = nodal_affine_map(tr)
            self._Mr = self._M.tocsr()
            self._row_maps: dict[tuple[int, int], Any] = {}
            return
        z, C = mx_control_map(tr)
        self.rows = int(C.shape[1])  # N + 1
        Ct = C.T  # (N + 1, nc)
        self._f = ca.Function("control_map", [z], [Ct])
        self._jac = ca.Function("control_map_jac", [z], [ca.jacobian(ca.vec(Ct), z)])

    def symbolic(self, z):
        """C (N + 1, nc) as a casadi expression of the MX symbol z."""
        import casadi as ca

        if self.affine:
            M = self._M.tocsc()
            sparsity = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(),
                                   M.indices.tolist())
            vec = ca.DM(sparsity, M.data.tolist()) @ z + ca.DM(self._b)
            return ca.reshape(vec, self.rows, self.nc)  # vec is column-major
        return self._f(z)

    def values(self, z: np.ndarray) -> np.ndarray:
        """C (N + 1, nc) at z."""
        z = np.asarray(z, float)
        if self.affine:
            return (self._Mr @ z + self._b).reshape(self.nc, self.rows).T.copy()
        return np.asarray(self._f(z), float)

    def values_batch(self, Z: np.ndarray) -> np.ndarray:
        """C (N + 1, nc, B) for the B rows of Z (the numpy backend's batches)."""
        Z = np.atleast_2d(np.asarray(Z, float))
        if self.affine:  # one sparse product for all columns; vec(C) is column-major
            V = self._Mr @ Z.T + self._b[:, None]
            return V.reshape(self.nc, self.rows, Z.shape[0]).transpose(1, 0, 2).copy()
        return np.stack([self.values(z) for z in Z], axis=2)

    def vjp(self, z: np.ndarray, Cbar: np.ndarray, start: int = 0) -> np.ndarray:
        """z̄ (nz, nadj) for adjoints C̄ (n, nc, nadj) of the rows start .. start + n - 1 (the
        rest zero). Affine maps multiply by the transposed rows of M that belong to those grid
        rows only (cached per row range: multiple shooting asks for each segment's)."""
        Cbar = np.asarray(Cbar, float)
        n, _, nadj = Cbar.shape
        if self.affine:
            key = (start, n)
            Mt = self._row_maps.get(key)
            if Mt is None:  # vec(C) is column-major over (rows, nc): (k, i) at i rows + k
                idx = np.arange(self.nc)[:, None] * self.rows + np.arange(start, start + n)
                Mt = self._Mr[idx.ravel()].T.tocsr()
                self._row_maps[key] = Mt
            return np.asarray(Mt @ Cbar.transpose(1, 0, 2).reshape(self.nc * n, nadj))
        full = np.zeros((self.rows, self.nc, nadj))
        full[start:start + n] = Cbar
        vec = full.transpose(1, 0, 2).reshape(self.rows * self.nc, nadj)  # col-major vec(C)
        return self._jacobian(z).T @ vec

    def _jacobian(self, z: np.ndarray):
        import scipy.sparse as sp

        if self.affine:
            return self._M
        return sp.csc_matrix(self._jac(np.asarray(z, float)).tocsc())

    def columns(self, z: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """For each z_i: (rows k, columns j, values) of the nonzeros of ∂C/∂z_i."""
        Jc = self._jacobian(z)
        out = []
        for i in range(Jc.shape[1]):
            lo, hi = Jc.indptr[i], Jc.indptr[i + 1]
            idx = np.asarray(Jc.indices[lo:hi], int)
            val = np.asarray(Jc.data[lo:hi], float)
            keep = val != 0
            idx, val = idx[keep], val[keep]
            out.append((idx % self.rows, idx // self.rows, val))  # vec is column-major
        return out
