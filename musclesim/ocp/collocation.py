"""Direct collocation of a :class:`~musclesim.ocp.problem.Problem`: Radau IIA on a mesh, IPOPT.

The same problem objects the parameter optimisation (Eqs. 16-28) solves, transcribed
differently: instead of integrating the dynamics (Eq. 1) forward and differentiating the
end point, the states at every mesh and collocation point are NLP variables and the dynamics
are equality constraints (defects). An open-loop-unstable motion (the jump's slow, deep
countermovement, balanced on the toe hinge for ~0.7 s) stays well conditioned, because no
variable acts over more than one mesh interval.

Decision vector (physical units; the NLP sees it divided by the variable scales)::

    w = [ x_k (k = 0..N, mesh points) | x_{i,j} (i = 0..N-1, j = 1..d-1, interior
          collocation points) | u_k (k = 0..N, linear controls; N values, constant) | t_f ]

with t_f only when it is free (:class:`FreeFinalTime`) or an event time (:class:`EventTime`).
The mesh is uniform in normalised time, t_k = t_f k/N, h = t_f/N.

On interval i with collocation points tau_1 < ... < tau_d = 1 (Radau IIA, stage order d,
order 2d - 1; tau_0 = 0 is the interval start) the state is the polynomial through
x_{i,0} = x_i, x_{i,1..d-1} and x_{i,d} = x_{i+1}; the defects are

    sum_r C_{rj} x_{i,r} - h f(t_{i,j}, x_{i,j}, u_{i,j}) = 0,     j = 1..d,

and the running cost (Eq. 6) is the quadrature h sum_j B_j L(t_{i,j}, x_{i,j}, u_{i,j}).
Radau IIA is L-stable, which the stiff tendon states need (trapezoidal collocation rings on
them). Constraints:

* x_0 = x0 (Eq. 2, as bounds);
* the path constraints S(t, x) <= 0 (Eq. 5) and C(t, x, u) <= 0 (Eq. 4) pointwise at every mesh
  point (the pointwise form that Eqs. 12-15 integrate), or at every collocation point too
  (``path_points="collocation"``);
* psi(t_f, x_N) = 0 (Eq. 3), theta(t_f, x_N) <= 0 (Eq. 20);
* an :class:`EventTime` becomes a phase end: its signal is 0 at t_f and on the right side of
  zero (>= 0 for "falling", <= 0 for "rising") at every mesh point before it, so t_f is the
  first crossing at the mesh's resolution; t_f in (0, horizon] (or the horizon bounds' upper).

The NLP is assembled from blocks (:mod:`musclesim.ocp.blocknlp`): the dynamics (and the
running cost's integrand) at every collocation point, the path rows and the event signal at
every mesh point, and the terminal functions, each a function of that point's state, control
and t_f; the defects' polynomial slopes are a constant sparse matrix. Each block's Jacobian
and Hessian are derived once on its few inputs and compiled to C (cached per machine), so
IPOPT gets the exact sparse Jacobian and Hessian of the Lagrangian without casadi deriving
them for the whole mesh (the jump at N = 100: 2 s to build the NLP, against 46 s for the
expanded whole-mesh graph, and 0.02 s of derivatives an iteration, against 0.2 s).
The dynamics must be C2 where the solution goes: a model's kinks
(heel law, slack tendon, fibre guards) are smoothed for the NLP (``Model.smoothed``), and the
result is checked interval by interval with the exact model
(:func:`musclesim.integrate.reference.interval_defects`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from musclesim.errors import MusclesimError, closest
from musclesim.ocp.blocknlp import Block, BlockNLP
from musclesim.ocp.problem import EventTime, FreeFinalTime, Problem
from musclesim.ocp.solution import Solution
from musclesim.ocp.transcription import Transcription
from musclesim.trajectory import Trajectory

log = logging.getLogger("musclesim.ocp")

CONTROL_KINDS = ("linear", "constant")
HESSIANS = ("exact", "limited-memory")
PARALLEL = ("serial", "thread")
PATH_POINTS = ("mesh", "collocation")
#: IPOPT's initial barrier parameter for a warm start (a mesh refinement).
WARM_MU = 1e-5


@dataclass(frozen=True, kw_only=True)
class DirectCollocation:
    """How to transcribe a problem by direct collocation (module docstring) and solve it.

    Parameters (all keyword-only):
        intervals: mesh intervals N (uniform in normalised time).
        degree: Radau IIA collocation points per interval d (order 2d - 1); 2 is the 3rd-order
            scheme, 3 (default) the 5th-order one.
        controls: "linear" (values at the mesh points, linear in between) or "constant"
            (one value per interval).
        hessian: "exact" (the Hessian of the Lagrangian by casadi AD) or "limited-memory".
        state_bounds: mapping state name -> (lower, upper): boxes on the state variables that
            keep IPOPT's trial points where the model is defined (they should not be active at
            the solution; :attr:`Solution.info` ``"active_state_bounds"`` lists any that are).
        final_time_bounds: (lower, upper) of t_f (s) for an event or free final time; ``None``:
            the problem's own (FreeFinalTime bounds; an event's (0.05 horizon, horizon), or its
            horizon bounds' upper end).
        state_scales: mapping state name -> typical magnitude (the NLP variables and defects
            are divided by it); unnamed states: max(|lower|, |upper|) of finite state bounds,
            else max(1, largest |x| of the guess and x0).
        max_iter, tol: IPOPT's iteration limit and tolerance (``constr_viol_tol`` = tol too).
        verbose: print IPOPT's header and every 25th iteration line, or nothing.
        ipopt_options: extra IPOPT options (names with or without the ``ipopt.`` prefix).
        control_nodes: linear controls only: the number of nodal values per control, uniform
            over [0, t_f] and linear in between (the paper's parameterisation, Eq. 23, e.g.
            21); ``intervals`` must be a multiple of ``control_nodes - 1`` so that every node
            is a mesh point. None: a value at every mesh point.
        compile: compile the blocks' functions and derivatives (the dynamics at a point, the
            path rows, the event signal; :mod:`musclesim.ocp.blocknlp`) to C, once per
            machine; the casadi VM when False, when no compiler is found or with
            ``MUSCLESIM_COMPILE=0``.
        parallel: "serial" or "thread": evaluate the blocks' instances on two threads.
        path_points: where the path constraints hold: "mesh" (the mesh points) or
            "collocation" (the interior Radau points too: a constraint active for long
            stretches, such as the sit-to-stand's toe row, is then not violated between
            the mesh points).
    """

    intervals: int = 100
    degree: int = 3
    controls: str = "linear"
    hessian: str = "exact"
    state_bounds: Mapping[str, tuple[float, float]] | None = None
    final_time_bounds: tuple[float, float] | None = None
    state_scales: Mapping[str, float] | None = None
    max_iter: int = 1000
    tol: float = 1e-6
    verbose: bool = True
    ipopt_options: Mapping[str, Any] | None = None
    control_nodes: int | None = None
    compile: bool = True
    parallel: str = "serial"
    path_points: str = "mesh"

    def __post_init__(self) -> None:
        if not isinstance(self.intervals, int) or self.intervals < 1:
            raise MusclesimError(f"DirectCollocation: intervals must be an integer >= 1, got "
                                 f"{self.intervals!r}")
        if not isinstance(self.degree, int) or not 1 <= self.degree <= 9:
            raise MusclesimError(f"DirectCollocation: degree must be an integer in 1..9, got "
                                 f"{self.degree!r}")
        for name, value, valid in (("controls", self.controls, CONTROL_KINDS),
                                   ("hessian", self.hessian, HESSIANS)):
            if value not in valid:
                raise MusclesimError(f"DirectCollocation: {name}='{value}' is not valid; valid: "
                                     f"{', '.join(valid)} ({closest(str(value), valid)})")
        if self.final_time_bounds is not None:
            lo, up = (float(v) for v in self.final_time_bounds)
            if not (np.isfinite(lo) and np.isfinite(up) and 0.0 < lo < up):
                raise MusclesimError(f"DirectCollocation: final_time_bounds need 0 < lower < "
                                     f"upper, got {self.final_time_bounds!r}")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise MusclesimError(f"DirectCollocation: max_iter must be >= 1: {self.max_iter!r}")
        if self.control_nodes is not None:
            w = self.control_nodes
            if self.controls != "linear" or not isinstance(w, int) or w < 2 or \
                    self.intervals % (w - 1):
                raise MusclesimError(
                    f"DirectCollocation: control_nodes={w!r} needs controls='linear', an integer "
                    f">= 2 and intervals ({self.intervals}) a multiple of control_nodes - 1")
        if self.path_points not in PATH_POINTS:
            raise MusclesimError(f"DirectCollocation: path_points='{self.path_points}' is not "
                                 f"valid; valid: {', '.join(PATH_POINTS)}")
        if self.parallel not in PARALLEL:
            raise MusclesimError(f"DirectCollocation: parallel='{self.parallel}' is not valid; "
                                 f"valid: {', '.join(PARALLEL)}")
        if not float(self.tol) > 0.0:
            raise MusclesimError(f"DirectCollocation: tol must be > 0: {self.tol}")

    def refined(self, factor: int = 2) -> DirectCollocation:
        """The same method on a mesh ``factor`` times finer (N -> factor N)."""
        from dataclasses import replace

        return replace(self, intervals=self.intervals * int(factor))

    def settings(self) -> dict[str, Any]:
        return {"transcription": "radau", "intervals": self.intervals, "degree": self.degree,
                "controls": self.controls, "hessian": self.hessian, "tol": self.tol,
                "max_iter": self.max_iter, "path_points": self.path_points}


def _interpolation(N: int, nodes: int) -> np.ndarray:
    """W (N+1, nodes): the values at the N+1 mesh points of the linear interpolant of
    ``nodes`` uniform nodal values (Eq. 23)."""
    tau = np.linspace(0.0, 1.0, N + 1)
    W = np.zeros((N + 1, nodes))
    for j in range(nodes):
        e = np.zeros(nodes)
        e[j] = 1.0
        W[:, j] = np.interp(tau, np.linspace(0.0, 1.0, nodes), e)
    return W


def radau_coefficients(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau, C, B) of Radau IIA with ``degree`` points: tau (d+1,) = [0, tau_1 .. tau_d = 1];
    C (d+1, d+1) with C[r, j] = l_r'(tau_j) (the derivative of the Lagrange basis through tau
    at the points; column 0 unused); B (d+1,) the quadrature weights (B[0] = 0)."""
    import casadi as ca

    tau = np.array([0.0, *ca.collocation_points(degree, "radau")])
    d = degree
    C = np.zeros((d + 1, d + 1))
    B = np.zeros(d + 1)
    for r in range(d + 1):
        coeff = np.array([1.0])
        for s in range(d + 1):
            if s != r:
                coeff = np.convolve(coeff, [1.0, -tau[s]]) / (tau[r] - tau[s])
        poly = np.poly1d(coeff)
        dpoly = poly.deriv()
        C[r] = dpoly(tau)
        B[r] = poly.integ()(1.0)
    B[0] = 0.0  # Radau: the start point carries no weight (it is not a collocation point)
    return tau, C, B


@dataclass
class _Layout:
    """Where everything sits in w (module docstring)."""

    n: int
    m: int
    N: int
    d: int
    controls: str
    time_free: bool
    control_nodes: int | None = None

    @property
    def n_mesh(self) -> int:
        return self.n * (self.N + 1)

    @property
    def n_inner(self) -> int:
        return self.n * self.N * (self.d - 1)

    @property
    def n_ctrl(self) -> int:
        """Control columns: nodal values (linear) or one per interval (constant)."""
        if self.controls == "constant":
            return self.N
        return self.control_nodes or self.N + 1

    @property
    def n_u(self) -> int:
        return self.m * self.n_ctrl

    @property
    def nw(self) -> int:
        return self.n_mesh + self.n_inner + self.n_u + (1 if self.time_free else 0)

    def split(self, w):
        """(X (n, N+1), Xc (n, N (d-1)), U (m, N+1 or N), tf or None) of w (numbers or MX)."""
        import casadi as ca

        n, m, N, d = self.n, self.m, self.N, self.d
        a, b = self.n_mesh, self.n_mesh + self.n_inner
        c = b + self.n_u
        rs = (lambda v, r, k: ca.reshape(v, r, k)) if not isinstance(w, np.ndarray) else (
            lambda v, r, k: np.reshape(v, (k, r)).T)
        X = rs(w[:a], n, N + 1)
        Xc = rs(w[a:b], n, N * (d - 1)) if d > 1 else None
        U = rs(w[b:c], m, self.n_u // m)
        tf = w[c] if self.time_free else None
        return X, Xc, U, tf

    def join(self, X: np.ndarray, Xc: np.ndarray | None, U: np.ndarray,
             tf: float | None) -> np.ndarray:
        parts = [X.T.ravel()]
        if self.d > 1:
            parts.append(Xc.T.ravel())
        parts.append(U.T.ravel())
        if self.time_free:
            parts.append([tf])
        return np.concatenate(parts)


def supports(problem: Problem, method: DirectCollocation) -> str | None:
    """None if the collocation can transcribe ``problem``, else the reason it cannot."""
    if problem.backend != "casadi":
        return ("direct collocation needs the problem's functions as casadi expressions "
                "(backend='casadi'); numpy functions cannot be differentiated by the NLP")
    return None


def _final_time(problem: Problem, method: DirectCollocation) -> tuple[bool, float, float, float]:
    """(free, lower, upper, guess) of t_f."""
    ft = problem.final_time
    if isinstance(ft, FreeFinalTime):
        lo, up, g = ft.lower, ft.upper, ft.guess
    elif isinstance(ft, EventTime):
        up = ft.horizon_bounds[1] if ft.free_horizon else ft.horizon
        lo, g = 0.05 * up, 0.5 * up
    else:
        return False, float(ft), float(ft), float(ft)
    if method.final_time_bounds is not None:
        lo, up = (float(v) for v in method.final_time_bounds)
    return True, lo, up, float(np.clip(g, lo, up))


def _col(v) -> Any:
    import casadi as ca

    return ca.vertcat(*v) if isinstance(v, (list, tuple)) else v


class RadauCollocation(Transcription):
    """The collocation NLP of one problem (module docstring): built once, solved from any
    guess with :meth:`solve`."""

    name = "radau collocation"
    supports = staticmethod(supports)

    def __init__(self, problem: Problem, method: DirectCollocation) -> None:
        reason = supports(problem, method)
        if reason is not None:
            raise MusclesimError(f"Problem '{problem.name}': {reason}")
        import casadi as ca

        self.problem, self.method = problem, method
        p = problem
        n, m, N, d = p.n, p.m, method.intervals, method.degree
        free, self.tf_lo, self.tf_hi, self.tf_guess = _final_time(p, method)
        self.layout = L = _Layout(n, m, N, d, method.controls, free, method.control_nodes)
        self.tau, C, B = radau_coefficients(d)

        self.C, self.B = C, B
        # --- pointwise functions of z = [x, u, t_f], q = [t / t_f] at a mesh point
        z, q = ca.SX.sym("z", n + m + 1), ca.SX.sym("q", 1)
        xs, us, ts = z[:n], z[n:n + m], q[0] * z[n + m]
        rows = []
        if p.path_state_inequality is not None:
            rows.append(_col(p.path_state_inequality(ts, xs)))
        if p.path_control_inequality is not None:
            rows.append(_col(p.path_control_inequality(ts, xs, us)))
        self.path_rows = int(sum(r.shape[0] for r in rows))
        self._path_point = ca.Function("path", [z, q], [ca.vertcat(*rows)]) if rows else None
        ev = p.event
        if ev is not None:
            sig = _col(ev.signal(ts, xs, us, _col(p.dynamics(ts, xs, us))))
            sign = 1.0 if ev.direction == "falling" else -1.0
            self._event_point = ca.Function("event", [z, q], [sign * sig])
        t_build = time.perf_counter()
        blocks, S, P, c, pobj, self.groups = self._assemble()
        self.ng = S.shape[0]
        self.nlp = BlockNLP(blocks, L.nw, S, P, c, pobj, compile=method.compile,
                            label="radau")
        self.lbg = np.concatenate([np.zeros(b - a) if kind == "eq" else np.full(b - a, -np.inf)
                                   for a, b, kind in self.groups.values()])
        self.ubg = np.zeros(self.ng)
        self.build_time = time.perf_counter() - t_build
        self._fns1 = None
        self._built = {}

        # --- bounds in physical units
        lbx, ubx = np.full((n, N + 1), -np.inf), np.full((n, N + 1), np.inf)
        lbc, ubc = np.full((n, N * (d - 1)), -np.inf), np.full((n, N * (d - 1)), np.inf)
        for name, (lo, up) in (method.state_bounds or {}).items():
            i = p.state_index(name)
            lbx[i], ubx[i], lbc[i], ubc[i] = lo, up, lo, up
        lbx[:, 0] = ubx[:, 0] = p.x0
        nu_cols = L.n_u // m
        lbu = np.repeat(p.control_lower[:, None], nu_cols, axis=1)
        ubu = np.repeat(p.control_upper[:, None], nu_cols, axis=1)
        self.lbw = L.join(lbx, lbc, lbu, self.tf_lo if free else None)
        self.ubw = L.join(ubx, ubc, ubu, self.tf_hi if free else None)

    # --- the NLP as blocks (musclesim.ocp.blocknlp) ---------------------------------------
    def _index(self) -> tuple[Callable, Callable, Callable, int | None]:
        """Index functions of w: mesh state k, interior point (i, j), control column; t_f's."""
        L = self.layout
        n, m, d = L.n, L.m, L.d
        b_u = L.n_mesh + L.n_inner

        def ix(k: int) -> np.ndarray:
            return k * n + np.arange(n)

        def ic(i: int, j: int) -> np.ndarray:
            return L.n_mesh + (i * (d - 1) + j - 1) * n + np.arange(n)

        def iu(col: int) -> np.ndarray:
            return b_u + col * m + np.arange(m)

        return ix, ic, iu, (L.nw - 1 if L.time_free else None)

    def _control_weights(self, i: int, tau: float) -> np.ndarray:
        """Weights of the control columns giving u at normalised time (i + tau) / N (the
        linear interpolant through the mesh values, or the nodal values of Eq. 23; the
        interval's value for constant controls)."""
        L = self.layout
        wts = np.zeros(L.n_ctrl)
        if L.controls == "constant":
            wts[min(i, L.N - 1)] = 1.0
            return wts
        W = _interpolation(L.N, L.control_nodes) if L.control_nodes is not None else None
        for k, c in ((i, 1.0 - tau), (i + 1, tau)):
            if c == 0.0 or k > L.N:
                continue
            if W is None:
                wts[k] += c
            else:
                wts += c * W[k]
        return wts

    def _point_rows(self, x_idx: np.ndarray, weights: np.ndarray) -> tuple[list, list, list]:
        """Triplets (row, col, value) of A for z = [x, u, t_f] at one point."""
        L = self.layout
        n, m = L.n, L.m
        _, _, iu, itf = self._index()
        rows, cols, vals = list(range(n)), list(x_idx), [1.0] * n
        for col in np.flatnonzero(weights):
            rows += list(n + np.arange(m))
            cols += list(iu(int(col)))
            vals += [float(weights[col])] * m
        if itf is not None:
            rows.append(n + m)
            cols.append(itf)
            vals.append(1.0)
        return rows, cols, vals

    def _assemble(self):
        """(blocks, S, P, c, p, groups) of the collocation NLP (module docstring): the
        dynamics at every collocation point, the path rows and the event signal at every mesh
        point, and the terminal functions are blocks; the defects' polynomial slopes are S."""
        import casadi as ca

        p, L = self.problem, self.layout
        n, m, N, d = L.n, L.m, L.N, L.d
        ix, ic, iu, itf = self._index()
        tf_const = 0.0 if L.time_free else self.tf_lo
        nzp = n + m + 1
        # q = [t / t_f, h / t_f]: the function (and its compiled code) does not depend on N
        z, q = ca.SX.sym("z", nzp), ca.SX.sym("q", 2)
        xs, us, tfs = z[:n], z[n:n + m], z[n + m]
        ts = q[0] * tfs
        has_L = p.running_cost is not None
        h = q[1] * tfs
        out = [h * _col(p.dynamics(ts, xs, us))]
        if has_L:
            out.append(h * _col(p.running_cost(ts, xs, us)))
        point_fn = ca.Function("point", [z, q], [ca.vertcat(*out)])
        nr_pt = n + (1 if has_L else 0)

        def point_block(name: str, fn, instances: list[tuple[np.ndarray, np.ndarray, float]]):
            rows, cols, vals = [], [], []
            for k, (x_idx, wts, _) in enumerate(instances):
                r, c_, v = self._point_rows(x_idx, wts)
                rows += [k * nzp + ri for ri in r]
                cols += c_
                vals += v
            K = len(instances)
            A = sp.csr_matrix((vals, (rows, cols)), shape=(K * nzp, L.nw))
            a = np.zeros(K * nzp)
            a[nzp - 1::nzp] = tf_const
            Q = np.array([tq for _, _, tq in instances]).T
            return Block(name, fn, A, a, Q)

        blocks = []
        # dynamics at the collocation points, instance i d + j - 1
        pts = []
        for i in range(N):
            for j in range(1, d + 1):
                x_idx = ic(i, j) if j < d else ix(i + 1)
                pts.append((x_idx, self._control_weights(i, self.tau[j]),
                            ((i + self.tau[j]) / N, 1.0 / N)))
        blocks.append(point_block("dynamics", point_fn, pts))
        nr_all = [N * d * nr_pt]
        # defects: sum_r C[r, j] x_{i,r} (S) - h f (P)
        S_r, S_c, S_v, P_r, P_c, P_v = [], [], [], [], [], []
        pobj = []
        for i in range(N):
            xr = [ix(i)] + [ic(i, r) for r in range(1, d)] + [ix(i + 1)]
            for j in range(1, d + 1):
                row0 = i * n * d + (j - 1) * n
                for r in range(d + 1):
                    if self.C[r, j] != 0.0:
                        S_r += list(row0 + np.arange(n))
                        S_c += list(xr[r])
                        S_v += [self.C[r, j]] * n
                inst = i * d + j - 1
                P_r += list(row0 + np.arange(n))
                P_c += list(inst * nr_pt + np.arange(n))
                P_v += [-1.0] * n
                if has_L:
                    pobj.append((inst * nr_pt + n, self.B[j]))
        groups = {"defects": (0, n * d * N, "eq")}
        k = n * d * N
        r_base = nr_all[0]
        # terminal functions of (t_f, x_N): cost, equalities, inequalities
        zt = ca.SX.sym("zt", n + 1)
        xf, tff = zt[:n], zt[n]
        t_out, t_rows = [], {}
        cost_row = None
        if p.terminal_cost is not None:
            cost_row = 0
            t_out.append(_col(p.terminal_cost(tff, xf)))
        pos = len(t_out)
        for key, fn in (("terminal_equality", p.terminal_equality),
                        ("terminal_inequality", p.terminal_inequality)):
            if fn is not None:
                v = _col(fn(tff, xf))
                t_out.append(v)
                t_rows[key] = (pos, pos + v.shape[0])
                pos += v.shape[0]
        if t_out:
            tfn = ca.Function("terminal", [zt, ca.SX.sym("q", 0)], [ca.vertcat(*t_out)])
            rows = list(range(n)) + ([n] if itf is not None else [])
            cols = list(ix(N)) + ([itf] if itf is not None else [])
            A = sp.csr_matrix(([1.0] * len(rows), (rows, cols)), shape=(n + 1, L.nw))
            a = np.zeros(n + 1)
            a[n] = tf_const
            blocks.append(Block("terminal", tfn, A, a, np.zeros((0, 1))))
            if cost_row is not None:
                pobj.append((r_base + cost_row, 1.0))
            for key in ("terminal_equality", "terminal_inequality"):
                if key in t_rows:
                    lo, up = t_rows[key]
                    P_r += list(k + np.arange(up - lo))
                    P_c += list(r_base + np.arange(lo, up))
                    P_v += [1.0] * (up - lo)
                    groups[key] = (k, k + up - lo,
                                   "eq" if key == "terminal_equality" else "ineq")
                    k += up - lo
            r_base += pos
        # path rows at the mesh points
        mesh = [(ix(kk), self._control_weights(kk, 0.0) if kk < N else
                 self._control_weights(N - 1, 1.0), (kk / N,)) for kk in range(N + 1)]
        if self.path_rows:
            pr = self.path_rows
            where = mesh
            if self.method.path_points == "collocation":  # and the interior Radau points
                where = mesh + [(ic(i, j), self._control_weights(i, self.tau[j]),
                                 ((i + self.tau[j]) / N,))
                                for i in range(N) for j in range(1, d)]
            K = len(where)
            blocks.append(point_block("path", self._path_point, where))
            P_r += list(k + np.arange(pr * K))
            P_c += list(r_base + np.arange(pr * K))
            P_v += [1.0] * (pr * K)
            groups["path"] = (k, k + pr * K, "ineq")
            k += pr * K
            r_base += pr * K
        if p.event is not None:
            blocks.append(point_block("event", self._event_point, mesh))
            P_r.append(k)
            P_c.append(r_base + N)
            P_v.append(1.0)
            groups["event"] = (k, k + 1, "eq")
            k += 1
            P_r += list(k + np.arange(N))
            P_c += list(r_base + np.arange(N))
            P_v += [-1.0] * N
            groups["event_side"] = (k, k + N, "ineq")
            k += N
            r_base += N + 1
        S = sp.csr_matrix((S_v, (S_r, S_c)), shape=(k, L.nw))
        P = sp.csr_matrix((P_v, (P_r, P_c)), shape=(k, r_base))
        pv = np.zeros(r_base)
        for r, v in pobj:
            pv[r] += v
        return blocks, S, P, np.zeros(L.nw), pv, groups

    # --- the Transcription interface -------------------------------------------------------
    @property
    def nw(self) -> int:
        return self.layout.nw

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lbw.copy(), self.ubw.copy()

    def guess(self, start: Trajectory | Solution | np.ndarray | None = None) -> np.ndarray:
        """w from a w vector, a Trajectory or Solution (resampled), or None (generic)."""
        if isinstance(start, np.ndarray):
            w0 = start.reshape(-1)
            if w0.size != self.layout.nw:
                raise MusclesimError(f"a collocation guess vector needs {self.layout.nw} "
                                     f"entries, got {w0.size}")
            return w0.astype(float)
        return self.guess_from(start)

    def evaluate(self, w: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        return self.constraints(np.asarray(w, float))

    def constraint_kinds(self) -> dict[str, str]:
        return {name: kind for name, (_, _, kind) in self.groups.items()}

    def derivatives(self, w: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """dJ/dw and the sparse dc/dw (exact: the blocks' compiled derivatives)."""

        fns = self._unscaled()
        _, grad = fns["grad_f"](w, [])
        _, jac = fns["jac_g"](w, [])
        return np.asarray(grad, float).ravel(), _dm_to_scipy(jac)

    def _unscaled(self) -> dict:
        if self._fns1 is None:
            self._fns1 = self.nlp.functions(np.ones(self.layout.nw), np.ones(self.ng))
        return self._fns1

    # --- guesses --------------------------------------------------------------------------
    def times(self, tf: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mesh times (N+1,), interior collocation times (N (d-1),), control times)."""
        N, d = self.layout.N, self.layout.d
        tm = np.linspace(0.0, tf, N + 1)
        h = tf / N
        tc = np.array([tm[i] + self.tau[j] * h for i in range(N) for j in range(1, d)])
        if self.layout.controls == "constant":
            tu = tm[:-1]
        elif self.layout.control_nodes is not None:
            tu = np.linspace(0.0, tf, self.layout.control_nodes)
        else:
            tu = tm
        return tm, tc, tu

    def guess_from(self, guess: Trajectory | Solution | None,
                   tf: float | None = None) -> np.ndarray:
        """w from a trajectory (states and controls interpolated at the mesh and collocation
        times; t_f = its last time unless given), a collocation :class:`Solution` (its
        trajectory), or None (the generic guess: x = x0 everywhere, controls mid-range (0
        where unbounded), t_f = the problem's guess)."""
        p, L = self.problem, self.layout
        if isinstance(guess, Solution):
            guess = guess.trajectory
        if guess is None:
            tf = self.tf_guess if tf is None else tf
            tm, tc, tu = self.times(tf)
            mid = np.where(np.isfinite(p.control_lower) & np.isfinite(p.control_upper),
                           0.5 * (p.control_lower + p.control_upper), 0.0)
            X = np.repeat(p.x0[:, None], L.N + 1, axis=1)
            Xc = np.repeat(p.x0[:, None], tc.size, axis=1)
            U = np.repeat(mid[:, None], tu.size, axis=1)
        else:
            if not isinstance(guess, Trajectory):
                raise MusclesimError("a collocation guess is a Trajectory, a Solution or None, "
                                     f"got {type(guess).__name__}")
            if tuple(guess.state_names) != p.state_names:
                raise MusclesimError(f"the guess trajectory's states {list(guess.state_names)[:4]}"
                                     f"... are not the problem's {list(p.state_names)[:4]}...")
            tf = float(guess.t[-1]) if tf is None else tf
            tf = float(np.clip(tf, self.tf_lo, self.tf_hi)) if L.time_free else self.tf_lo
            tm, tc, tu = self.times(tf)
            s = guess.t[-1] / tf  # the guess is stretched onto [0, tf]

            def interp(arr, ts):
                return np.array([np.interp(ts * s, guess.t, arr[:, i])
                                 for i in range(arr.shape[1])])

            X, Xc, U = interp(guess.x, tm), interp(guess.x, tc), interp(guess.u, tu)
            X[:, 0] = p.x0
        U = np.clip(U, p.control_lower[:, None], p.control_upper[:, None])
        return L.join(X, Xc if L.d > 1 else None, U, tf if L.time_free else None)

    def _scales(self, w0: np.ndarray) -> np.ndarray:
        p, L = self.problem, self.layout
        X, _, _, tf = L.split(w0)
        s = np.maximum(1.0, np.maximum(np.max(np.abs(X), axis=1), np.abs(p.x0)))
        for name, (lo, up) in (self.method.state_bounds or {}).items():
            if np.isfinite(lo) and np.isfinite(up):
                s[p.state_index(name)] = max(abs(lo), abs(up))
        for name, v in (self.method.state_scales or {}).items():
            s[p.state_index(name)] = float(v)
        su = np.where(np.isfinite(p.control_lower) & np.isfinite(p.control_upper),
                      np.maximum(np.abs(p.control_lower), np.abs(p.control_upper)), 1.0)
        nu_cols = L.n_u // L.m
        D = L.join(np.repeat(s[:, None], L.N + 1, axis=1),
                   np.repeat(s[:, None], L.N * (L.d - 1), axis=1) if L.d > 1 else None,
                   np.repeat(su[:, None], nu_cols, axis=1), self.tf_hi if L.time_free else None)
        return D, s

    # --- solving --------------------------------------------------------------------------
    def _solver(self, D: np.ndarray, sx: np.ndarray, warm: bool = False):
        import casadi as ca

        key = (tuple(np.round(D, 12)), warm)
        if key in self._built:
            return self._built[key]
        L = self.layout
        # defects in units of each state's scale
        gs = np.ones(self.ng)
        a, b, _ = self.groups["defects"]
        gs[a:b] = np.tile(1.0 / sx, L.d * L.N)
        opts = {"ipopt.max_iter": self.method.max_iter, "ipopt.tol": self.method.tol,
                "ipopt.constr_viol_tol": self.method.tol,
                # stop once the point has been "acceptable" (100 tol, primal 10 tol) for 15
                # iterations: near the jump's optimum IPOPT otherwise creeps for hundreds of
                # iterations with steps of 1e-5 and gains < 1e-4 m
                "ipopt.acceptable_tol": 100 * self.method.tol,
                "ipopt.acceptable_constr_viol_tol": 10 * self.method.tol,
                "ipopt.acceptable_iter": 15,
                "ipopt.print_level": 5 if self.method.verbose else 0, "ipopt.sb": "yes",
                "ipopt.print_frequency_iter": 25,
                "print_time": False, "ipopt.mu_strategy": "adaptive",
                "ipopt.nlp_scaling_method": "gradient-based",
                # the derivatives come from the blocks (no casadi AD through the NLP graph)
                "calc_lam_p": False, "no_nlp_grad": True}
        if warm:  # near a solution: a small barrier parameter, points kept near their bounds
            opts.update({"ipopt.mu_init": WARM_MU, "ipopt.bound_push": 1e-8,
                         "ipopt.bound_frac": 1e-8, "ipopt.mu_strategy": "monotone"})
        if self.method.hessian == "limited-memory":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        for k, v in (self.method.ipopt_options or {}).items():
            opts[k if "." in k or k == "print_time" else f"ipopt.{k}"] = v
        fns = self.nlp.functions(D, gs, parallel=self.method.parallel)
        for name in ("grad_f", "jac_g", "hess_lag"):
            opts[name] = fns[name]
        solver = ca.nlpsol("radau", "ipopt", fns["nlp"], opts)
        self._built[key] = (solver, gs)
        return solver, gs

    def solve(self, w0: np.ndarray, *, warm: bool = False) -> Solution:
        """IPOPT from w0 (physical units); ``warm``: w0 is (interpolated from) a solution, so
        IPOPT starts with a small barrier parameter (:data:`WARM_MU`) instead of pushing the
        point away from its active bounds."""
        t_start = time.perf_counter()
        w0 = np.clip(np.asarray(w0, float), self.lbw, self.ubw)
        D, sx = self._scales(w0)
        solver, gs = self._solver(D, sx, warm)
        t_built = time.perf_counter()
        res = solver(x0=w0 / D, lbx=self.lbw / D, ubx=self.ubw / D, lbg=self.lbg, ubg=self.ubg)
        stats = solver.stats()
        w = np.asarray(res["x"], float).ravel() * D
        return self.solution(w, stats=stats, wall_time=time.perf_counter() - t_start,
                             build_time=t_built - t_start)

    # --- reading a point ------------------------------------------------------------------
    def constraints(self, w: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        J, g = self._unscaled()["fg"](w)
        g = np.asarray(g, float).ravel()
        return float(J), {name: g[a:b] for name, (a, b, _) in self.groups.items()}

    def violation(self, groups: Mapping[str, np.ndarray]) -> float:
        worst = 0.0
        for name, (_, _, kind) in self.groups.items():
            v = groups[name]
            if v.size:
                worst = max(worst, float(np.max(np.abs(v) if kind == "eq" else np.maximum(v, 0))))
        return worst

    def defect_violation(self, groups: Mapping[str, np.ndarray], sx: np.ndarray) -> float:
        """Largest defect in units of each state's scale."""
        L = self.layout
        return float(np.max(np.abs(groups["defects"]) / np.tile(sx, L.d * L.N)))

    def trajectory(self, w: np.ndarray) -> Trajectory:
        """States at every mesh and collocation point (time-ordered) and the controls there."""
        L, p = self.layout, self.problem
        X, Xc, U, tf = L.split(w)
        tf = self.tf_lo if tf is None else float(tf)
        tm, tc, tu = self.times(tf)
        t = np.concatenate([tm, tc])
        x = np.hstack([X, Xc]) if L.d > 1 else X
        order = np.argsort(t, kind="stable")
        t, x = t[order], x[:, order].T
        u = self.control_fn(w)(t)
        return Trajectory(t=t, x=x, u=u, state_names=p.state_names, control_names=p.control_names,
                          events={p.event.name: tf} if p.event is not None else {})

    def control_fn(self, w: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        L = self.layout
        _, _, U, tf = L.split(w)
        tf = self.tf_lo if tf is None else float(tf)
        _, _, tu = self.times(tf)
        U = np.array(U)
        N = L.N

        if L.controls == "linear":
            def fn(t):
                t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, tf)
                return np.array([np.interp(t, tu, U[i]) for i in range(L.m)]).T
        else:
            def fn(t):
                t = np.atleast_1d(np.asarray(t, float))
                k = np.clip(np.floor(t / (tf / N)).astype(int), 0, N - 1)
                return U[:, k].T
        return fn

    def solution(self, w: np.ndarray, *, stats: Mapping[str, Any] | None = None,
                 wall_time: float = 0.0, build_time: float = 0.0) -> Solution:
        L = self.layout
        J, groups = self.constraints(w)
        _, sx = self._scales(w)
        viol = self.violation({k: (v / np.tile(sx, L.d * L.N) if k == "defects" else v)
                               for k, v in groups.items()})
        stats = dict(stats or {})
        status = str(stats.get("return_status", "evaluated (not optimised)"))
        ok = (bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level") and \
            viol <= max(1e-5, 100 * self.method.tol)
        X, _, _, tf = L.split(w)
        tf = self.tf_lo if tf is None else float(tf)
        active = []
        for name, (lo, up) in (self.method.state_bounds or {}).items():
            i = self.problem.state_index(name)
            row = np.asarray(X)[i, 1:]
            if np.any(row <= lo + 1e-9 * max(1.0, abs(lo))) or np.any(
                    row >= up - 1e-9 * max(1.0, abs(up))):
                active.append(name)
        nit = int(stats.get("iter_count", 0))
        msg = f"ipopt: {status}" if ok else (
            f"ipopt: {status}; max violation {viol:.3e} (defects in state scales) after {nit} "
            f"iterations: try another guess, more intervals or more iterations")
        log.info("radau collocation (N=%d, d=%d): %s, J = %.8g, violation %.2e, %d iterations, "
                 "%.1f s", L.N, L.d, status, J, viol, nit, wall_time)
        return Solution(
            success=ok, message=msg, z=w, J=J, constraints=groups, max_violation=viol, nit=nit,
            nfev=int(stats.get("n_call_nlp_f", 0)), ngev=int(stats.get("n_call_nlp_grad_f", 0)),
            integrations=0, wall_time=wall_time, tf=tf, trajectory=self.trajectory(w),
            history=(), _control_fn=self.control_fn(w),
            info={"transcription": "radau", "intervals": L.N, "degree": L.d,
                  "controls": L.controls, "control_nodes": L.control_nodes,
                  "build_time": build_time,
                  "active_state_bounds": active, "state_scales": sx,
                  "defect_max": self.defect_violation(groups, sx),
                  "event_time": tf if self.problem.event is not None else None,
                  "ipopt_status": status},
        )


def _dm_to_scipy(M) -> sp.csc_matrix:
    """A casadi sparse matrix (DM) as scipy CSC."""
    spc = M.sparsity()
    return sp.csc_matrix((np.asarray(M.nonzeros(), float), np.asarray(spc.row()),
                          np.asarray(spc.colind())), shape=(M.size1(), M.size2()))


def solve_collocation(problem: Problem, method: DirectCollocation,
                      guess: Trajectory | Solution | np.ndarray | None = None) -> Solution:
    """Transcribe ``problem`` by Radau collocation and solve it from ``guess`` (a Trajectory,
    a previous Solution — e.g. on a coarser mesh —, a w vector, or None: the generic guess)."""
    tr = RadauCollocation(problem, method)
    return tr.solve(tr.guess(guess), warm=isinstance(guess, Solution))


def solve_meshes(problem: Problem, method: DirectCollocation,
                 guess: Trajectory | Solution | np.ndarray | None,
                 meshes: tuple[int, ...], *, stop_on_failure: bool = True) -> list[Solution]:
    """Solve ``problem`` on each mesh of ``meshes`` (interval counts; ``method``'s other
    settings) in turn: the first from ``guess``, each next one warm-started from the previous
    solution; with ``stop_on_failure``, stops after the first mesh that does not converge.
    Returns the solutions, coarsest first. Each stage is the front door,
    ``musclesim.ocp.solve(problem, method on N intervals, start)``."""
    from dataclasses import replace

    from .solve import solve

    out: list[Solution] = []
    start = guess
    for N in meshes:
        sol = solve(problem, replace(method, intervals=int(N)), start)
        out.append(sol)
        log.info("%s on %d intervals: %s, J = %.6g", problem.name, N, sol.message, sol.J)
        if stop_on_failure and not sol.success:
            break
        start = sol
    return out
