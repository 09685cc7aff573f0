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
  point (the pointwise form that Eqs. 12-15 integrate);
* psi(t_f, x_N) = 0 (Eq. 3), theta(t_f, x_N) <= 0 (Eq. 20);
* an :class:`EventTime` becomes a phase end: its signal is 0 at t_f and on the right side of
  zero (>= 0 for "falling", <= 0 for "rising") at every mesh point before it, so t_f is the
  first crossing at the mesh's resolution; t_f in (0, horizon] (or the horizon bounds' upper).

All intervals' defects and quadratures are one casadi Function mapped over the mesh; IPOPT
gets the exact sparse Jacobian and, by default, the exact Hessian of the Lagrangian (casadi
algorithmic differentiation). The dynamics must be C2 where the solution goes: a model's kinks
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

from musclesim.errors import MusclesimError, closest
from musclesim.ocp.problem import EventTime, FreeFinalTime, Problem
from musclesim.ocp.solution import Solution
from musclesim.trajectory import Trajectory

log = logging.getLogger("musclesim.ocp")

CONTROL_KINDS = ("linear", "constant")
HESSIANS = ("exact", "limited-memory")
#: gcc flags of the compiled NLP: -O1 compiles the Hessian code several times faster than -O2
#: for a small loss in run time (measured in ``benchmarks/collocation.py``).
COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")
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
        expand: expand the NLP to casadi's scalar graph (SX) before differentiating: the
            Hessian of the Lagrangian is then a sparse symbolic graph, several times cheaper than
            the matrix graph's forward-over-reverse sweeps.
        control_nodes: linear controls only: the number of nodal values per control, uniform
            over [0, t_f] and linear in between (the paper's parameterisation, Eq. 23, e.g.
            21); ``intervals`` must be a multiple of ``control_nodes - 1`` so that every node
            is a mesh point. None: a value at every mesh point.
        compile: compile the NLP's functions to C (cached per machine; the casadi VM when no
            compiler is found or ``MUSCLESIM_COMPILE=0``). Off by default: the jump's NLP
            (N = 50, not expanded) was 51 MB of C and took 356 s to compile at -O1; an
            iteration then took 0.13 s, against 0.63 s in the VM (0.22 s expanded).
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
    compile: bool = False
    expand: bool = True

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
        if not float(self.tol) > 0.0:
            raise MusclesimError(f"DirectCollocation: tol must be > 0: {self.tol}")

    def refined(self, factor: int = 2) -> DirectCollocation:
        """The same method on a mesh ``factor`` times finer (N -> factor N)."""
        from dataclasses import replace

        return replace(self, intervals=self.intervals * int(factor))

    def settings(self) -> dict[str, Any]:
        return {"transcription": "radau", "intervals": self.intervals, "degree": self.degree,
                "controls": self.controls, "hessian": self.hessian, "tol": self.tol,
                "max_iter": self.max_iter}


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


class RadauCollocation:
    """The collocation NLP of one problem (module docstring): built once, solved from any
    guess with :meth:`solve`."""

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

        # --- one interval: defects and quadrature, mapped over the mesh
        x0s = ca.SX.sym("x0", n)
        Xi = ca.SX.sym("Xi", n, d)  # points 1..d (the last one is the next mesh point)
        ua, ub = ca.SX.sym("ua", m), ca.SX.sym("ub", m)
        t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
        pts = [x0s] + [Xi[:, j] for j in range(d)]
        defects, quad = [], 0
        for j in range(1, d + 1):
            tj = t0 + self.tau[j] * h
            uj = ua + self.tau[j] * (ub - ua) if method.controls == "linear" else ua
            fj = _col(p.dynamics(tj, pts[j], uj))
            slope = sum(C[r, j] * pts[r] for r in range(d + 1))
            defects.append(slope - h * fj)
            if p.running_cost is not None:
                quad += B[j] * h * _col(p.running_cost(tj, pts[j], uj))
        interval = ca.Function("radau_interval", [x0s, Xi, ua, ub, t0, h],
                               [ca.vertcat(*defects), quad], {"cse": True})
        self.interval = interval

        # --- pointwise functions at a mesh point (path rows, event signal)
        xs, us, ts = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("t")
        rows, names = [], []
        if p.path_state_inequality is not None:
            r = _col(p.path_state_inequality(ts, xs))
            rows.append(r)
            names += [f"state path {i}" for i in range(r.shape[0])]
        if p.path_control_inequality is not None:
            r = _col(p.path_control_inequality(ts, xs, us))
            rows.append(r)
            names += [f"control path {i}" for i in range(r.shape[0])]
        self.path_rows = len(names)
        self.path_fn = ca.Function("path", [ts, xs, us], [ca.vertcat(*rows) if rows else
                                                          ca.SX(0, 1)], {"cse": True})
        ev = p.event
        if ev is not None:
            sig = _col(ev.signal(ts, xs, us, _col(p.dynamics(ts, xs, us))))
            sign = 1.0 if ev.direction == "falling" else -1.0
            self.event_fn = ca.Function("event", [ts, xs, us], [sign * sig], {"cse": True})

        # --- the NLP in physical variables; scaling is applied in solve()
        w = ca.MX.sym("w", L.nw)
        X, Xc, U, tf = L.split(w)
        if tf is None:
            tf = self.tf_lo
        hstep = tf / N
        t_mesh = ca.linspace(0, 1, N + 1).T * tf  # (1, N+1)
        if method.controls == "linear":
            if method.control_nodes is not None:  # nodal values, linear onto the mesh points
                Umesh = U @ ca.DM(_interpolation(N, method.control_nodes).T)
            else:
                Umesh = U
            Ua, Ub = Umesh[:, :N], Umesh[:, 1:]
        else:
            Ua, Ub = U, U
            Umesh = ca.horzcat(U, U[:, -1])
        Xin = []
        for i in range(N):
            inner = [Xc[:, i * (d - 1) + j] for j in range(d - 1)] if d > 1 else []
            Xin.append(ca.horzcat(*inner, X[:, i + 1]))
        mapped = interval.map(N)
        dfx, qx = mapped(X[:, :N], ca.horzcat(*Xin), Ua, Ub, t_mesh[:, :N],
                         ca.repmat(hstep, 1, N))
        g_parts = [ca.vec(dfx)]  # defects (n d N), = 0
        groups = {"defects": (0, n * d * N, "eq")}
        k = n * d * N
        J = ca.sum2(qx) if p.running_cost is not None else 0
        xf = X[:, N]
        if p.terminal_cost is not None:
            J = J + _col(p.terminal_cost(tf, xf))
        for key, fn, kind in (("terminal_equality", p.terminal_equality, "eq"),
                              ("terminal_inequality", p.terminal_inequality, "ineq")):
            if fn is not None:
                v = _col(fn(tf, xf))
                g_parts.append(v)
                groups[key] = (k, k + v.shape[0], kind)
                k += v.shape[0]
        if self.path_rows:
            P = self.path_fn.map(N + 1)(t_mesh, X, Umesh)
            g_parts.append(ca.vec(P))
            groups["path"] = (k, k + self.path_rows * (N + 1), "ineq")
            k += self.path_rows * (N + 1)
        if ev is not None:
            E = self.event_fn.map(N + 1)(t_mesh, X, Umesh)
            g_parts.append(E[:, N].T)
            groups["event"] = (k, k + 1, "eq")
            k += 1
            g_parts.append(-E[:, :N].T)
            groups["event_side"] = (k, k + N, "ineq")
            k += N
        self.groups = groups
        self.ng = k
        self.w, self.J, self.g = w, J, ca.vertcat(*g_parts)
        self.lbg = np.concatenate([np.zeros(b - a) if kind == "eq" else np.full(b - a, -np.inf)
                                   for a, b, kind in groups.values()])
        self.ubg = np.zeros(k)
        self._fg = ca.Function("fg", [w], [J, self.g])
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
        wh = ca.MX.sym("wh", L.nw)
        J, g = self._fg(ca.DM(D) * wh)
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
                "ipopt.nlp_scaling_method": "gradient-based", "expand": self.method.expand}
        if warm:  # near a solution: a small barrier parameter, points kept near their bounds
            opts.update({"ipopt.mu_init": WARM_MU, "ipopt.bound_push": 1e-8,
                         "ipopt.bound_frac": 1e-8, "ipopt.mu_strategy": "monotone"})
        if self.method.hessian == "limited-memory":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        for k, v in (self.method.ipopt_options or {}).items():
            opts[k if "." in k or k == "print_time" else f"ipopt.{k}"] = v
        nlp = {"x": wh, "f": J, "g": ca.DM(gs) * g}
        solver = ca.nlpsol("radau", "ipopt", nlp, opts)
        if self.method.compile:
            solver = _compiled(solver, opts)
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
        J, g = self._fg(w)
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


def _compiled(solver, opts: dict):
    """The same IPOPT solver on the NLP's functions (objective, constraints, their Jacobian
    and the Hessian of the Lagrangian) compiled to C once per machine
    (:func:`musclesim.native.compiled.build_library`); the VM solver if compilation fails."""
    import tempfile
    from pathlib import Path

    import casadi as ca

    from musclesim.native.compiled import build_library, compilation_enabled

    if not compilation_enabled():
        return solver
    try:
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp) / "radau_nlp.c"
            solver.generate_dependencies(c_file.name, {"with_header": False})
            # casadi writes into the working directory
            Path(c_file.name).replace(c_file)
            src = c_file.read_text()
        t0 = time.perf_counter()
        lib = build_library(src, "radau_nlp", flags=COMPILE_FLAGS, key_extra=ca.__version__)
        log.info("radau collocation: NLP functions compiled (%.1f s, cached in %s)",
                 time.perf_counter() - t0, lib.parent)
        return ca.nlpsol("radau", "ipopt", str(lib), opts)
    except Exception as exc:  # noqa: BLE001 - any failure falls back to the VM
        log.warning("radau collocation: C compilation failed (%s: %s); using the casadi VM",
                    type(exc).__name__, exc)
        return solver


def solve_collocation(problem: Problem, method: DirectCollocation,
                      guess: Trajectory | Solution | np.ndarray | None = None) -> Solution:
    """Transcribe ``problem`` by Radau collocation and solve it from ``guess`` (a Trajectory,
    a previous Solution — e.g. on a coarser mesh —, a w vector, or None: the generic guess)."""
    tr = RadauCollocation(problem, method)
    if isinstance(guess, np.ndarray):
        w0 = guess.reshape(-1)
        if w0.size != tr.layout.nw:
            raise MusclesimError(f"a collocation guess vector needs {tr.layout.nw} entries, got "
                                 f"{w0.size}")
    else:
        w0 = tr.guess_from(guess)
    return tr.solve(w0, warm=isinstance(guess, Solution))
