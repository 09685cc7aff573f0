"""Multiple shooting of the paper's parameterisation: the same nodal controls and fixed-step
grid as the parameter optimisation (Eqs. 21-24), integrated in K segments.

Single shooting integrates the whole motion from x0 (Eq. 2), so a motion that is unstable
open-loop (balancing on the toe hinge for ~0.7 s) makes J and c(z) ill-conditioned: a change of
one nodal value grows through every later step. Here the grid of N steps over [0, t_f] (Eq. 22)
is cut at K segment boundaries b_0 = 0 < b_1 < ... < b_K = N (on control nodes where they
allow); each segment starts from its own state, a variable, and is integrated by the same step
map (:mod:`musclesim.ocp.stepmap`); continuity at the boundaries is an equality constraint.

Decision vector (physical units; the NLP divides it by the variable scales)::

    w = [ z (the method's nodal values and t_f, Eq. 24) | s_1 .. s_{K-1} (segment start
          states, n each) ]

Constraints: the continuity defects y_end(segment j)[:n] - s_{j+1} = 0 (n (K-1)); the terminal
equalities and inequalities (Eqs. 3, 20) at the final grid point; and the path-constraint
integrals (Eqs. 12-15, "integral" or "summed"), each the sum of its segments' integrals (every
segment's integral states start at 0) <= path_epsilon. The running cost (Eq. 7) is summed the
same way.

Derivatives are exact: the step map's Jacobians at every grid point (one compiled casadi
Function evaluated over the whole grid at once) are chained backwards through each segment,
Lambda_k = Lambda_{k+1} dy_{k+1}/dy_k, which gives every segment end's Jacobian with respect to
its start state and to every step input c_k; the control map (affine in z for nodal controls,
:class:`~musclesim.ocp.stepmap.ControlMap`) carries the latter to z. The NLP is solved by SLSQP
(the SQP of Fig. 1) on the scaled variables.

Problems: a fixed or free final time (:class:`FreeFinalTime`). An :class:`EventTime` (t_f
the first crossing on the grid) has no multiple-shooting form here: pose it with its phase end
explicit (free t_f, the signal = 0 at t_f as a terminal equality and on the right side of
zero as a path row), as :func:`musclesim.tasks.cmj.problem.build_paper_problem` does.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import Problem
from musclesim.ocp.solution import Solution
from musclesim.ocp.transcription import Transcription
from musclesim.trajectory import Trajectory

log = logging.getLogger("musclesim.ocp")


class _Stalled(Exception):
    """Raised by the SLSQP callback to stop a stalled run (MultipleShooting.stall_iterations)."""


@dataclass(frozen=True, kw_only=True)
class MultipleShooting:
    """Multiple shooting of ``shooting``'s parameterisation (module docstring).

    Parameters (all keyword-only):
        segments: K, the number of segments; each spans ~t_f / K (keep it <= ~0.1 s for an
            unstable motion).
        shooting: the parameter optimisation whose controls, grid, scheme and path-constraint
            mode are shot in segments (its ``max_iter`` and ``tol`` are used too; ``nlp``,
            ``gradient``, ``engine`` are not: the derivatives here are exact).
        state_scales: mapping state name -> typical magnitude of the segment start states
            (variables and continuity defects are divided by it); unnamed states: max(1,
            largest |x| of the initial guess trajectory and x0).
        stall_iterations: stop when ``stall_iterations`` SLSQP iterations in a row have not
            improved the best *feasible* iterate (largest violation <= :meth:`feasibility_tol`)
            by more than ``stall_tol`` (max(1, |J|)); None (default): SLSQP's own test and
            ``max_iter`` only. Near an optimum of an unstable motion SLSQP's quasi-Newton
            steps make the continuity defects swing between 1e-6 and 1e-2 for hundreds of
            iterations while J changes by < 1e-4 of itself; this stops that and says so.
        stall_tol: the relative improvement of J that counts as progress (default 1e-5).
        objective_scale: SLSQP minimises objective_scale J (its ``ftol`` = the shooting
            method's ``tol`` then applies to the scaled J). SLSQP's quasi-Newton model starts
            from the identity, so this sets how large its first steps are against J's
            curvature: on the jump (J in metres) 0.01 keeps the iterates within 1e-7 of
            continuity where 1 lets the defects swing to 1e-2-1e-1.

    Whatever the stop, the returned point is the last iterate if it is feasible and at least
    as good as every feasible iterate, else the best feasible iterate (the message says which).
    """

    segments: int = 12
    shooting: ParameterOptimization = field(default_factory=ParameterOptimization)
    state_scales: Mapping[str, float] | None = None
    stall_iterations: int | None = None
    stall_tol: float = 1e-5
    objective_scale: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.segments, int) or self.segments < 1:
            raise MusclesimError(f"MultipleShooting: segments must be an integer >= 1, got "
                                 f"{self.segments!r}")
        if not isinstance(self.shooting, ParameterOptimization):
            raise MusclesimError("MultipleShooting: shooting must be a ParameterOptimization")
        if self.shooting.parameterization not in ("linear", "constant"):
            raise MusclesimError("MultipleShooting: needs nodal controls (parameterization "
                                 "'linear' or 'constant')")
        if self.shooting.path_constraints == "nodes":
            raise MusclesimError("MultipleShooting: path_constraints must be 'integral' or "
                                 "'summed'")
        if self.stall_iterations is not None and (not isinstance(self.stall_iterations, int)
                                                  or self.stall_iterations < 1):
            raise MusclesimError(f"MultipleShooting: stall_iterations must be None or an "
                                 f"integer >= 1, got {self.stall_iterations!r}")
        if not float(self.objective_scale) > 0.0:
            raise MusclesimError(f"MultipleShooting: objective_scale must be > 0, got "
                                 f"{self.objective_scale!r}")
        if not float(self.stall_tol) > 0.0:
            raise MusclesimError(f"MultipleShooting: stall_tol must be > 0, got "
                                 f"{self.stall_tol!r}")

    def feasibility_tol(self) -> float:
        """The largest violation (continuity in state scales, terminal and path rows) of a
        point called feasible: max(1e-6, 100 tol of the shooting method)."""
        return max(1e-6, 100 * self.shooting.tol)

    def settings(self) -> dict[str, Any]:
        return {"transcription": "multiple shooting", "segments": self.segments,
                **self.shooting.settings()}


def supports(problem: Problem, method: MultipleShooting) -> str | None:
    """None if multiple shooting can transcribe ``problem``, else the reason."""
    if problem.backend != "casadi":
        return "multiple shooting runs the casadi step map: the problem needs backend='casadi'"
    if problem.event is not None:
        return ("an EventTime has no multiple-shooting form: pose the phase end explicitly "
                "(FreeFinalTime, the signal = 0 at t_f as a terminal equality and on its side "
                "of zero as a path row; see musclesim.ocp.multiple_shooting)")
    return None


class SegmentedShooting(Transcription):
    """The multiple-shooting NLP of one problem: evaluation, exact Jacobians, solve."""

    name = "multiple shooting"
    supports = staticmethod(supports)

    def __init__(self, problem: Problem, method: MultipleShooting) -> None:
        reason = supports(problem, method)
        if reason is not None:
            raise MusclesimError(f"Problem '{problem.name}': {reason}")
        import casadi as ca

        from musclesim.native.compiled import compile_function
        from musclesim.ocp.layout import build_layout
        from musclesim.ocp.stepmap import ControlMap, build_step_map, probe_dims_casadi

        self.problem, self.method = problem, method
        po = method.shooting
        self.tr = tr = build_layout(problem, po, probe_dims_casadi(problem))
        self.map = build_step_map(tr)
        self.controls = ControlMap(tr)
        self.R = self.controls.rows - 1  # steps; row R is the zero-length last step
        n, ny = problem.n, self.map.ny
        self.n, self.ny, self.nc, self.no = n, ny, self.map.nc, self.map.no
        K = min(method.segments, self.R)
        nodes = po.nodes if po.parameterization == "linear" else po.nodes + 1
        bounds = np.round(np.linspace(0, self.R, K + 1)).astype(int)
        aligned = np.round(np.linspace(0, self.R, nodes)).astype(int)
        if K < nodes and (nodes - 1) % K == 0:  # boundaries on control nodes
            bounds = aligned[:: (nodes - 1) // K]
        self.edges = bounds
        self.K = K
        step = self.map.step
        y, c = ca.SX.sym("y", ny), ca.SX.sym("c", self.nc)
        yn, o = step(y, c)
        jac = ca.Function("ms_step_jac", [y, c], [ca.jacobian(yn, y), ca.jacobian(yn, c),
                                                  ca.jacobian(o, y), ca.jacobian(o, c)],
                          {"cse": True})
        self._step = compile_function(step)
        try:  # the step Jacobians at every grid point in one C loop (native/batched.py)
            from musclesim.native.batched import BatchedFunction

            self._jac_rows = BatchedFunction(jac)
        except RuntimeError as exc:  # no compiler: casadi's map in its VM (slower)
            log.info("multiple shooting: step Jacobians in the casadi VM (%s)", exc)
            self._jac_rows = None
        self._jac = jac.map(self.R + 1)
        self._fwd = {}
        rows = self.map.rows
        self.cost_row = rows["cost"].start
        self.eq_rows = np.arange(rows["equality"].start, rows["equality"].stop) \
            if "equality" in rows else np.array([], int)
        self.ineq_rows = np.arange(rows["inequality"].start, rows["inequality"].stop) \
            if "inequality" in rows else np.array([], int)
        self.run = 1 if problem.running_cost is not None else 0
        self.n_path = tr.n_path  # integral states after the running cost
        self.nz = tr.nz
        self._nw = tr.nz + n * (K - 1)
        self.n_cont = n * (K - 1)
        self.nceq = self.n_cont + self.eq_rows.size
        self.ncin = self.ineq_rows.size + self.n_path
        self.lbw = np.concatenate([tr.lb, np.full(self.n_cont, -np.inf)])
        self.ubw = np.concatenate([tr.ub, np.full(self.n_cont, np.inf)])
        self._cache: tuple[bytes, dict] | None = None
        self._dcache: tuple[bytes, tuple] | None = None

    # --- evaluation -----------------------------------------------------------------------
    def _forward(self, rows: int):
        if rows not in self._fwd:
            self._fwd[rows] = self._step.mapaccum("ms_segment", rows)
        return self._fwd[rows]

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z, S (K-1, n)) of w."""
        w = np.asarray(w, float)
        return w[: self.nz], w[self.nz:].reshape(self.K - 1, self.n)

    def _run(self, w: np.ndarray) -> dict:
        key = np.asarray(w, float).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        z, S = self.split(w)
        C = self.controls.values(z)
        Y = np.empty((self.R + 1, self.ny))
        aug0 = np.zeros(self.ny - self.n)
        ends = []
        for j in range(self.K):
            a, b = self.edges[j], self.edges[j + 1]
            start = np.concatenate([self.problem.x0 if j == 0 else S[j - 1], aug0])
            Yj, _ = self._forward(b - a)(start, C[a:b].T)
            Yj = np.asarray(Yj, float).T
            Y[a] = start
            Y[a + 1: b + 1] = Yj
            ends.append(Yj[-1].copy())
        # the outputs at the final grid point (zero-length step R)
        _, oR = self._step(Y[self.R], C[self.R])
        oR = np.asarray(oR, float).ravel()
        ends = np.array(ends)
        out = {"z": z, "S": S, "C": C, "Y": Y, "ends": ends, "oR": oR,
               "ok": bool(np.all(np.isfinite(Y)) and np.all(np.isfinite(oR)))}
        self._cache = (key, out)
        return out

    def functions(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """J, c_eq (= 0), c_in (<= 0) at w."""
        r = self._run(w)
        n, ends, oR = self.n, r["ends"], r["oR"]
        cont = (ends[:-1, :n] - r["S"]).ravel()
        aug = ends[:, n:].sum(axis=0)  # sum of the segments' integrals
        J = oR[self.cost_row] + (aug[0] if self.run else 0.0)
        ceq = np.concatenate([cont, oR[self.eq_rows]])
        path = aug[self.run:] - self.tr.method.path_epsilon
        cin = np.concatenate([oR[self.ineq_rows], path])
        return float(J), ceq, cin

    def split_derivatives(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """dJ/dw (nw,), dc_eq/dw (nceq, nw), dc_in/dw (ncin, nw), exact (module docstring)."""
        key = np.asarray(w, float).tobytes()
        if self._dcache is not None and self._dcache[0] == key:
            return self._dcache[1]
        out = self._derivatives(w)
        self._dcache = (key, out)
        return out

    def _derivatives(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self._run(w)
        n, ny, nz, R = self.n, self.ny, self.nz, self.R
        if self._jac_rows is not None:
            A, B, Ao, Bo = self._jac_rows(np.hstack([r["Y"], r["C"]]))  # (R+1, ., .) each
        else:
            A, B, Ao, Bo = (np.asarray(v, float) for v in self._jac(r["Y"].T, r["C"].T))
            A = A.reshape(ny, R + 1, ny).transpose(1, 0, 2)
            B = B.reshape(ny, R + 1, self.nc).transpose(1, 0, 2)
            Ao = Ao.reshape(self.no, R + 1, ny).transpose(1, 0, 2)
            Bo = Bo.reshape(self.no, R + 1, self.nc).transpose(1, 0, 2)
        Ao_R, Bo_R = Ao[R], Bo[R]
        # d(end_j)/d(start_j) and d(end_j)/dz, by the backward chain through each segment
        d_start, d_z = [], []
        for j in range(self.K):
            a, b = self.edges[j], self.edges[j + 1]
            lam = np.eye(ny)
            Cbar = np.empty((b - a, self.nc, ny))  # the adjoints of this segment's inputs
            for k in range(b - 1, a - 1, -1):
                Cbar[k - a] = (lam @ B[k]).T
                lam = lam @ A[k]
            d_start.append(lam)
            d_z.append(self.controls.vjp(r["z"], Cbar, start=a).T)  # (ny, nz)
        # the final grid point's outputs: o_R(y_R, c_R), y_R = end of the last segment
        dO_z = Ao_R @ d_z[-1] + self.controls.vjp(r["z"], Bo_R.T[None], start=R).T  # (no, nz)
        dO_start = Ao_R @ d_start[-1]  # (no, ny) w.r.t. the last segment's start

        def wrt_w(seg: int, dz: np.ndarray, dstart: np.ndarray) -> np.ndarray:
            """Rows (·, nw) from derivatives w.r.t. z and segment ``seg``'s start state."""
            out = np.zeros((dz.shape[0], self.nw))
            out[:, :nz] = dz
            if seg > 0:
                c0 = nz + (seg - 1) * n
                out[:, c0:c0 + n] = dstart[:, :n]
            return out

        K = self.K
        rows_eq = []
        for j in range(K - 1):
            blk = wrt_w(j, d_z[j][:n], d_start[j][:n])
            c1 = nz + j * n
            blk[:, c1:c1 + n] -= np.eye(n)
            rows_eq.append(blk)
        last = K - 1
        rows_eq.append(wrt_w(last, dO_z[self.eq_rows], dO_start[self.eq_rows]))
        aug_rows = []
        for j in range(K):
            aug_rows.append(wrt_w(j, d_z[j][n:], d_start[j][n:]))
        aug = np.sum(aug_rows, axis=0)  # (ny - n, nw)
        gJ = wrt_w(last, dO_z[[self.cost_row]], dO_start[[self.cost_row]])[0]
        if self.run:
            gJ = gJ + aug[0]
        rows_in = [wrt_w(last, dO_z[self.ineq_rows], dO_start[self.ineq_rows]),
                   aug[self.run:]]
        return gJ, np.vstack(rows_eq), np.vstack(rows_in)

    # --- the Transcription interface -------------------------------------------------------
    @property
    def nw(self) -> int:
        return self._nw

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lbw.copy(), self.ubw.copy()

    def guess(self, start: np.ndarray | Trajectory | Solution | None = None) -> np.ndarray:
        """w from z (the parameterisation's parameters; the segment states by integrating
        it), w (z and the segment states), a Trajectory or Solution (controls resampled onto
        the nodes, states at the segment boundaries), or None (the parameterisation's
        default guess, integrated)."""
        if start is None or isinstance(start, np.ndarray) and start.size == self.nz:
            return self.guess_from(start)
        if isinstance(start, np.ndarray):
            if start.size != self.nw:
                raise MusclesimError(f"a multiple-shooting guess has {self.nz} (z) or "
                                     f"{self.nw} (w) entries, got {start.size}")
            return np.asarray(start, float).reshape(-1)
        traj = start.trajectory if isinstance(start, Solution) else start
        return self.guess_from(nodal_guess(self, traj), traj)

    def evaluate(self, w: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        J, ceq, cin = self.functions(w)
        return J, {"equality": ceq, "inequality": cin}

    def constraint_kinds(self) -> dict[str, str]:
        return {"equality": "eq", "inequality": "ineq"}

    def derivatives(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dJ, deq, din = self.split_derivatives(w)
        return dJ, np.vstack([deq, din])

    # --- guesses and solving --------------------------------------------------------------
    def guess_from(self, z0: np.ndarray | None, trajectory: Trajectory | None = None
                   ) -> np.ndarray:
        """w from z0 (the method's parameters; default its guess) and the segment start
        states from ``trajectory`` (interpolated at the boundary times, the trajectory
        stretched onto [0, t_f]) or, without one, from integrating z0 in one piece."""
        z0 = self.tr.guess.copy() if z0 is None else np.asarray(z0, float).reshape(-1)
        if z0.size != self.nz:
            raise MusclesimError(f"z0 has {z0.size} entries; the parameterisation has "
                                 f"{self.nz}")
        z0 = np.clip(z0, self.tr.lb, self.tr.ub)
        tf = float(self.tr.tf(z0))
        tb = self.edges[1:-1] * tf / self.R
        if trajectory is not None:
            s = trajectory.t[-1] / tf
            S = np.array([[np.interp(t * s, trajectory.t, trajectory.x[:, i])
                           for i in range(self.n)] for t in tb])
        else:
            C = self.controls.values(z0)
            Y, _ = self._forward(self.R)(np.concatenate([self.problem.x0,
                                                         np.zeros(self.ny - self.n)]), C[:-1].T)
            Y = np.asarray(Y, float).T
            S = Y[self.edges[1:-1] - 1, : self.n]
        return np.concatenate([z0, S.ravel()]) if S.size else z0

    def _scales(self, w0: np.ndarray) -> np.ndarray:
        from musclesim.ocp.scaling import Scaling

        z0, S = self.split(w0)
        Dz = Scaling.variables(self.tr.lb, self.tr.ub, z0, True)
        sx = np.maximum(1.0, np.abs(self.problem.x0))
        if S.size:
            sx = np.maximum(sx, np.abs(S).max(axis=0))
        for name, v in (self.method.state_scales or {}).items():
            sx[self.problem.state_index(name)] = float(v)
        self.state_scale = sx
        return np.concatenate([Dz, np.tile(sx, self.K - 1)])

    def solve(self, w0: np.ndarray, *, warm: bool = False) -> Solution:
        """SLSQP from w0 (physical units) on the scaled NLP (``warm`` changes nothing: SQP
        has no barrier parameter)."""
        from scipy.optimize import minimize

        t0 = time.perf_counter()
        po = self.method.shooting
        w0 = np.clip(np.asarray(w0, float), self.lbw, self.ubw)
        D = self._scales(w0)
        ceq_scale = np.concatenate([np.tile(1.0 / self.state_scale, self.K - 1),
                                    np.ones(self.eq_rows.size)])
        history, counts = [], {"f": 0, "g": 0}
        sJ = float(self.method.objective_scale)

        def fun(wh):
            counts["f"] += 1
            J, _, _ = self.functions(wh * D)
            return sJ * J

        def jac(wh):
            counts["g"] += 1
            gJ, _, _ = self.split_derivatives(wh * D)
            return sJ * gJ * D

        def ceq(wh):
            return self.functions(wh * D)[1] * ceq_scale

        def ceq_jac(wh):
            return self.split_derivatives(wh * D)[1] * ceq_scale[:, None] * D[None, :]

        def cin(wh):
            return -self.functions(wh * D)[2]

        def cin_jac(wh):
            return -self.split_derivatives(wh * D)[2] * D[None, :]

        feasible = self.method.feasibility_tol()
        stall = self.method.stall_iterations
        best: dict[str, Any] = {"J": np.inf, "w": None, "iteration": 0, "since": 0}

        def point(wh):  # J and the largest violation (continuity in state scales)
            J, ce, ci = self.functions(wh * D)
            return J, max(float(np.max(np.abs(ce * ceq_scale), initial=0)),
                          float(np.max(ci, initial=0)))

        def callback(wh):
            J, viol = point(wh)
            history.append({"iteration": len(history) + 1, "J": J, "max_violation": viol,
                            "elapsed": time.perf_counter() - t0})
            if po.verbose and (len(history) % 10 == 0 or len(history) < 3):
                log.info("multiple shooting %4d  J = %.8g  max viol %.2e  %.1f s",
                         len(history), J, viol, time.perf_counter() - t0)
            best["since"] += 1
            if viol <= feasible and J < best["J"]:
                if J < best["J"] - self.method.stall_tol * max(1.0, abs(J)):
                    best["since"] = 0
                best.update(J=J, w=np.array(wh, float), iteration=len(history))
            if stall is not None and best["w"] is not None and best["since"] >= stall:
                raise _Stalled

        cons = [{"type": "eq", "fun": ceq, "jac": ceq_jac}]
        if self.ncin:
            cons.append({"type": "ineq", "fun": cin, "jac": cin_jac})
        lb, ub = self.lbw / D, self.ubw / D
        try:
            res = minimize(fun, w0 / D, jac=jac, method="SLSQP", constraints=cons,
                           bounds=list(zip(lb, ub, strict=True)), callback=callback,
                           options={"maxiter": po.max_iter, "ftol": po.tol})
            wh, success, status = np.asarray(res.x, float), bool(res.success), str(res.message)
        except _Stalled:
            wh, success = best["w"], True
            status = (f"stalled: no feasible iterate improved J by more than "
                      f"{self.method.stall_tol:g} of itself in {stall} iterations (the best, "
                      f"iteration {best['iteration']}, is returned)")
        nit = len(history)
        if best["w"] is not None and wh is not best["w"]:
            J, viol = point(wh)
            if viol > feasible or J > best["J"]:
                status = (f"{status}; the last iterate (violation {viol:.2e}, J = {J:.8g}) is "
                          f"replaced by the best feasible one, iteration {best['iteration']}")
                wh = best["w"]
        w = np.asarray(wh, float) * D
        return self.solution(w, nit=nit, success=success, status=status,
                             wall_time=time.perf_counter() - t0, history=tuple(history),
                             counts=counts)

    # --- reading a point ------------------------------------------------------------------
    def trajectory(self, w: np.ndarray) -> Trajectory:
        """The states on the grid (each segment from its own start; the boundary grid point
        holds the segment's start state, so jumps of the continuity defects show)."""
        r = self._run(w)
        tf = float(self.tr.tf(r["z"]))
        t = np.linspace(0.0, tf, self.R + 1)
        p = self.problem
        C = r["C"]
        u = C[:, 2:2 + p.m]  # the controls at each step's start (its first stage)
        return Trajectory(t=t, x=r["Y"][:, : p.n], u=u, state_names=p.state_names,
                          control_names=p.control_names)

    def solution(self, w: np.ndarray, *, nit: int = 0, success: bool = True,
                 status: str = "evaluated (not optimised)", wall_time: float = 0.0,
                 history: tuple = (), counts: dict | None = None) -> Solution:
        J, ceq, cin = self.functions(w)
        z, _ = self.split(w)
        scale = getattr(self, "state_scale", np.maximum(1.0, np.abs(self.problem.x0)))
        cont = ceq[: self.n_cont].reshape(-1, self.n) / scale if self.n_cont else ceq[:0]
        groups = {"continuity": ceq[: self.n_cont],
                  "terminal_equality": ceq[self.n_cont:],
                  "terminal_inequality": cin[: self.ineq_rows.size],
                  "path": cin[self.ineq_rows.size:]}
        viol = max(float(np.max(np.abs(cont), initial=0)),
                   float(np.max(np.abs(groups["terminal_equality"]), initial=0)),
                   float(np.max(cin, initial=0)))
        ok = success and viol <= self.method.feasibility_tol()
        msg = f"slsqp: {status}" if ok else (f"slsqp: {status}; max violation {viol:.3e} "
                                             f"(continuity in state scales) after {nit} "
                                             f"iterations")
        tr = self.tr
        npar = tr.params.n_params
        span = float(tr.tf(z))
        params = tr.params

        def control_fn(t):
            return params.values(z[:npar], np.clip(np.asarray(t, float) / span, 0.0, 1.0))

        counts = counts or {}
        log.info("multiple shooting (K=%d, %d steps): %s, J = %.8g, violation %.2e, %d "
                 "iterations, %.1f s", self.K, self.R, status, J, viol, nit, wall_time)
        return Solution(
            success=ok, message=msg, z=w, J=J, constraints=groups, max_violation=viol,
            nit=nit, nfev=counts.get("f", 0), ngev=counts.get("g", 0),
            integrations=counts.get("f", 0), wall_time=wall_time, tf=span,
            trajectory=self.trajectory(w), history=history, _control_fn=control_fn,
            info={"transcription": "multiple shooting", "segments": self.K,
                  "segment_bounds": self.edges.tolist(), "steps": self.R,
                  "parameters": z.copy(), "continuity_max": float(np.max(np.abs(cont),
                                                                         initial=0))})


def solve_multiple_shooting(problem: Problem, method: MultipleShooting,
                            guess: np.ndarray | Trajectory | Solution | None = None,
                            ) -> Solution:
    """Transcribe ``problem`` by multiple shooting and solve it from ``guess``: z (the
    parameterisation's parameters, the segment states from integrating it), w (z and the
    segment states), a Trajectory or Solution (controls resampled onto the nodes, states at
    the segment boundaries), or None (the parameterisation's default guess)."""
    ms = SegmentedShooting(problem, method)
    return ms.solve(ms.guess(guess))


def nodal_guess(ms: SegmentedShooting, traj: Trajectory) -> np.ndarray:
    """z of the parameterisation from a trajectory's controls: the nodal values sampled at
    the node times of [0, t_f = traj's last time]."""
    from musclesim.ocp.controls import NodalControls

    prm = ms.tr.params
    if not isinstance(prm, NodalControls):
        raise MusclesimError("nodal_guess: needs nodal controls")
    tf = float(traj.t[-1])
    tau = np.linspace(0.0, 1.0, prm.nodes) if prm.kind == "linear" else \
        (np.arange(prm.nodes) + 0.5) / prm.nodes
    U = np.array([np.interp(tau * tf, traj.t, traj.u[:, i]) for i in range(traj.u.shape[1])])
    z = U.ravel()  # control after control, Eq. 24
    if ms.tr.time_parameter:
        z = np.append(z, tf)
    return z
