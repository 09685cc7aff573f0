"""Shooting with a lift-off event: the jump height where F_v first reaches zero.

The paper's formulation (free t_f, terminal constraint F_v(t_f) = 0, F_v ≥ 0 before) lets an SQP
iterate put t_f past the first lift-off, where the model's foot stays pinned to the ground and
the dynamics are meaningless; from a rough start the optimiser wanders there (we saw SLSQP trade
a −0.9 BW pull on the ground for height). This module solves the same jump with the lift-off as
an *event* instead: controls are w nodal values per muscle on a fixed horizon [0, T]; each
evaluation integrates the fixed grid (Rosenbrock-W, compiled), finds the first step where F_v
changes sign, and interpolates the crossing linearly inside that step (DESIGN.md: no
step-size-dependent event logic). J = Y_c + Ẏ_c²/2g at the crossing (Eq. 33) and the
path-constraint integral up to it (joint ranges and foot friction,
:meth:`musclesim.model.limits.ValidityLimits.rows`) are smooth functions of z as long as the
crossing stays in the same step and moves continuously between steps; their exact gradients come
from one reverse sweep each, seeded at the two grid points around the crossing.

The paper's final time t_f is the crossing time t_lo ≤ T; the horizon T plays the part of t_f in
the normalised time of the control nodes (Eq. 21).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger("musclesim.tasks.liftoff")

#: ε of the integral path constraint (Eqs. 12–15): 900 ∫ max(g, 0)² dt ≤ ε (g in rad and BW).
PATH_EPSILON = 1e-4
#: A solution is feasible when its path integral exceeds ε by at most this (1 % of ε): SLSQP
#: stops with an active constraint a hair above its bound.
VIOLATION_TOL = 1e-2 * PATH_EPSILON


@dataclass
class LiftoffResult:
    """Outcome of :func:`solve_liftoff`."""

    z: np.ndarray
    horizon: float
    nodes: int
    J: float
    liftoff_time: float
    penalty: float
    success: bool
    message: str
    nit: int
    nfev: int
    ngev: int
    wall_time: float
    history: list[dict] = field(default_factory=list)


class LiftoffShooting:
    """z ↦ lift-off height, path-constraint integral (joint ranges, friction) and their exact
    gradients.

    z = [controls, T]: ``kind="linear"``: w nodal values per muscle on [0, T] (Eq. 23, muscle
    after muscle as in Eq. 24); ``kind="switching"``: two switching times per muscle, as
    fractions of T (bang-bang between 0 and 1, starting off, or on where ``first_on``). The
    horizon T plays the part of the paper's t_f in the normalised time of Eq. 21; the final time
    of the jump is the lift-off event t_lo ≤ T. A bang-bang control enters each step as its
    average over the step, which keeps z ↦ J continuous in the switching times on a fixed grid.
    """

    def __init__(self, model, *, nodes: int, steps: int, kind: str = "linear",
                 first_on: tuple[bool, ...] | None = None, path_scale: float = 30.0,
                 compile: bool | None = None, native: bool | None = None) -> None:
        import casadi as ca

        from ..native.compiled import compilation_enabled

        self.model, self.nodes, self.steps, self.kind = model, nodes, steps, kind
        S = model.symbolic
        nx, nu = model.nx, model.nu
        g = model.description.gravity
        bw = model.body_weight
        y = ca.SX.sym("y", nx + 1)
        u0, u1 = ca.SX.sym("u0", nu), ca.SX.sym("u1", nu)
        h = ca.SX.sym("h")
        x = y[:nx]
        nq = model.nq
        from ..ocp.rosenbrock import RosenbrockW2
        from ..ocp.schemes import casadi_namespace

        scheme = RosenbrockW2(diagonal=lambda t, x_, u_: S.stiff_diagonal(x_, u_))

        def signals(x_, qdd_, P_):
            """F_v/BW, Eq. 33 height and the penalty integral at a state whose q̈ is known."""
            pos, vel = S.com(x_)
            # Eq. 33 with the rise counted only for upward velocity: a 'lift-off' while falling
            # (F_v can reach 0 in a collapse) must not score the ż² of the fall as height.
            rise = ca.fmax(vel[1], 0) ** 2 / (2 * g)
            fv = S.grf_from_accelerations(x_, qdd_)[1] / bw
            return ca.vertcat(fv, pos[1] + rise, P_)

        # One step also reports the signals of its *start* state, from the rate the scheme
        # evaluated there anyway (no extra dynamics evaluation per step for F_v).
        xn, f0 = scheme.step_and_rate(lambda t, x_, u_: S.rhs(x_, u_), 0.0, x, [u0, u1], h,
                                      casadi_namespace())
        # Eqs. 12-15 integrand: the joint ranges (the paper's knee/hip hyperextension are two of
        # their ends) and |F_h| <= mu F_v at the toe, at the step's start state (its q̈ known)
        rows = model.limits.rows(x[:nq], S.grf_from_accelerations(x, f0[nq:2 * nq]), bw)
        viol = path_scale ** 2 * sum(ca.fmax(r, 0) ** 2 for r in rows) * h
        out = signals(x, f0[nq:2 * nq], y[nx])
        from ..ocp.jit import have_compiler, jit_options

        use_c = (have_compiler() and compilation_enabled()) if compile is None else compile
        # native: forward and reverse sweeps as C loops (musclesim.native.sweeps); the casadi VM
        # graph below then serves trajectories and the rare crossing on the last grid point only.
        self.native = use_c if native is None else bool(native)
        opts = jit_options() if use_c and not self.native else {}
        # cse: common subexpressions merged (the twin repeats sin/cos of the joint angles in
        # every frame and both stages): 12 458 -> 7153 instructions, 558 -> 16 sin/cos
        step = ca.Function("liftoff_step", [y, ca.vertcat(u0, u1, h)],
                           [ca.vertcat(xn, y[nx] + viol), ca.vertcat(out, x)],
                           {**opts, "cse": True})
        xe, ue, Pe = ca.SX.sym("xe", nx), ca.SX.sym("ue", nu), ca.SX.sym("Pe")
        end = ca.Function("liftoff_end", [xe, ue, Pe],
                          [ca.vertcat(signals(xe, S.rhs(xe, ue)[nq:2 * nq], Pe), xe)])
        self.step, self.end = step, end
        acc = step.mapaccum("liftoff_steps", steps)
        n_ctrl = nu * nodes if kind == "linear" else 2 * nu
        z = ca.MX.sym("z", n_ctrl + 1)
        T = z[-1]
        hh = T / steps
        if kind == "linear":
            tau = np.arange(steps + 1) / steps
            Wm = np.zeros((steps + 1, nodes))
            for i, t_ in enumerate(tau):
                s_ = t_ * (nodes - 1)
                j = min(int(np.floor(s_)), nodes - 2)
                Wm[i, j], Wm[i, j + 1] = 1 - (s_ - j), s_ - j
            U = (ca.DM(Wm) @ ca.reshape(z[:n_ctrl], nodes, nu)).T  # (nu, N + 1)
            Ua, Ub = U[:, :-1], U[:, 1:]
        elif kind == "switching":
            first_on = tuple(first_on) if first_on is not None else (False,) * nu
            k = ca.DM(np.arange(steps)[None, :])
            rows = []
            for i in range(nu):
                s1, s2 = z[2 * i] * steps, z[2 * i + 1] * steps  # in steps
                inside = ca.fmax(0, ca.fmin(k + 1, s2) - ca.fmax(k, s1))  # fraction of step k
                rows.append(1 - inside if first_on[i] else inside)
            Ua = ca.vertcat(*rows)
            Ub = Ua
        else:
            raise ValueError(f"kind must be 'linear' or 'switching', got '{kind}'")
        x0 = model.standing_state()
        self.y0 = np.concatenate([x0, [0.0]])
        y0 = ca.DM(self.y0)
        Cm = ca.vertcat(Ua, Ub, ca.repmat(hh, 1, steps)).T  # (N, 2 nu + 1): step inputs c_k
        if kind == "linear":  # affine in z: numpy (casadi's call overhead was 1-30 ms here)
            self._ctrl = _LinearControls(Wm, nu, nodes, steps)
        else:
            self._ctrl = _CasadiControls(z, Cm, steps, 2 * nu + 1)
        self.lane_fd = None  # built on the first fd_gradients call
        self.sweeps = None
        if self.native:
            from ..native.sweeps import StepSweeps

            self.sweeps = StepSweeps(step, nadj=2)
        self._last: tuple | None = None  # (z bytes, Y, C) of the last native evaluation
        Y, O = acc(y0, Cm.T)  # Y: y after every step
        yN = Y[:, steps - 1]
        O = ca.horzcat(O, end(yN[:nx], Ub[:, steps - 1], yN[nx]))
        # (3 + nx, N + 1): F_v/BW, height, cumulative penalty, states at the grid points
        self.F = ca.Function("liftoff_traj", [z], [O[:3, :]])
        self.states = ca.Function("liftoff_states", [z], [O[3:, :], ca.horzcat(Ua, Ub[:, -1])])
        # both adjoints (J and the constraint) in one reverse sweep: two seed columns
        seeds = ca.MX.sym("seeds", 3 * (steps + 1), 2)
        self.vjp = ca.Function("liftoff_vjp", [z, seeds],
                               [ca.jtimes(ca.vec(O[:3, :]), z, seeds, True)])
        self.n_ctrl = n_ctrl
        self.nfev = 0
        self.ngev = 0

    def controls(self, z: np.ndarray) -> np.ndarray:
        """The step inputs c_k = [u(t_k), u(t_k+1), h] of every step, (N, 2 nu + 1)."""
        return self._ctrl.values(np.asarray(z, float))

    @staticmethod
    def _crossing(O: np.ndarray):
        fv = O[0]
        idx = np.flatnonzero((fv[:-1] > 0) & (fv[1:] <= 0))
        if len(idx) == 0:
            return None
        k = int(idx[0]) + 1
        s = fv[k - 1] / (fv[k - 1] - fv[k])
        return k, float(s)

    def evaluate(self, z: np.ndarray):
        """(J, penalty, lift-off time, O) at z; J = −inf where nothing lifts off."""
        self.nfev += 1
        O = self._native_signals(z) if self.sweeps is not None else np.asarray(self.F(z), float)
        if not np.all(np.isfinite(O[:, :])):
            bad = np.flatnonzero(~np.isfinite(O).all(axis=0))
            O = O[:, : bad[0]] if bad[0] > 1 else O[:, :1]
        cr = self._crossing(O)
        if cr is None:
            return -np.inf, np.inf, np.nan, O
        k, _ = cr
        s, J, P = _at_crossing(O[:, k - 1], O[:, k])
        return float(J), float(P), (k - 1 + s) * float(z[-1]) / self.steps, O

    def _native_signals(self, z: np.ndarray) -> np.ndarray:
        """O as from ``self.F`` but by the C forward sweep, stopped one grid point after the
        first F_v sign change (later columns are not needed); keeps Y, C for the gradient."""
        z = np.asarray(z, float)
        C = self.controls(z)
        Y, S, done = self.sweeps.forward(self.y0, C, stop_row=0)
        O = S[:done, :3].T  # (3, done): F_v/BW, height, penalty at grid points 0..done-1
        if done == self.steps and np.all(np.isfinite(O)) and self._crossing(O) is None:
            nx = self.model.nx
            last = np.asarray(self.end(Y[-1, :nx], C[-1, self.model.nu:2 * self.model.nu],
                                       Y[-1, nx]), float)
            O = np.column_stack([O, last[:3]])
        self._last = (z.tobytes(), Y, C)
        return O

    def _seeds(self, O: np.ndarray) -> tuple[int, np.ndarray]:
        """Crossing grid point k and the adjoint seeds on the signal rows 0..2 of O for J (0)
        and P (1): the derivative of the interpolated crossing value (Eq. 33 at F_v = 0)."""
        k, s = self._crossing(O)
        f0, f1 = O[0, k - 1], O[0, k]
        den = (f0 - f1) ** 2
        seed = np.zeros((O.shape[1], O.shape[0], 2))
        for j, row in enumerate((1, 2)):
            d = O[row, k] - O[row, k - 1]
            seed[k - 1, row, j] += 1 - s
            seed[k, row, j] += s
            seed[k - 1, 0, j] += d * (-f1) / den
            seed[k, 0, j] += d * f0 / den
        return k, seed

    def gradients(self, z: np.ndarray, O: np.ndarray):
        """dJ/dz and dP/dz at z (O from :meth:`evaluate`) by one reverse sweep (two seeds)."""
        self.ngev += 1
        z = np.asarray(z, float)
        k, seed = self._seeds(O)
        if self.sweeps is not None and k < self.steps:
            if self._last is None or self._last[0] != z.tobytes():
                self._native_signals(z)
            _, Y, C = self._last
            full_seed = np.zeros((k + 1, self.sweeps.no, 2))
            full_seed[:, :3] = seed[:k + 1]
            Cbar, _ = self.sweeps.reverse(Y, C, full_seed)  # steps 0..k carry the seeds
            G = [self._ctrl.vjp(z, Cbar[:, :, j]) for j in range(2)]
            return G[0], G[1]
        cols = [np.pad(seed[:, :, j], ((0, self.steps + 1 - seed.shape[0]), (0, 0))).T
                .ravel(order="F") for j in range(2)]  # casadi's vec is column-major
        G = np.asarray(self.vjp(z, np.column_stack(cols)), float)
        return G[:, 0], G[:, 1]

    def fd_gradients(self, z: np.ndarray, *, lanes: int = 8, upper: np.ndarray | None = None,
                     rel_step: float = float(np.finfo(float).eps) ** 0.5):
        """dJ/dz and dP/dz by forward differences, all perturbations integrated together on
        SIMD lanes (:class:`musclesim.native.lane_fd.LaneFD`: prefix sharing and per-lane lift-off).

        Step h_i = rel_step · max(1, |z_i|), reversed where z_i + h_i would exceed ``upper``
        (default 1 for the controls, T unbounded). A perturbation that
        does not lift off (or fails) gets a zero column and a warning.
        """
        from ..native.lane_fd import LaneFD

        self.ngev += 1
        z = np.asarray(z, float)
        if self.lane_fd is None or self.lane_fd.lanes != lanes:
            self.lane_fd = LaneFD(self.step, lanes=lanes)
        n = z.size
        ub = np.r_[np.ones(self.n_ctrl), np.inf] if upper is None else upper
        h = rel_step * np.maximum(1.0, np.abs(z))
        h = np.where(z + h > ub, -h, h)
        h = (z + h) - z  # exactly representable steps
        Cb = self.controls(z)
        N, nc = Cb.shape
        windows = []
        for i, (k, j, val) in enumerate(self._ctrl.columns(z)):
            if k.size == 0:
                windows.append((N, N, np.zeros((0, nc))))
                continue
            a, b = int(k.min()), int(k.max()) + 1
            rows = Cb[a:b].copy()
            np.add.at(rows, (k - a, j), h[i] * val)
            windows.append((a, b, rows))
        kc, rec = self.lane_fd.run(self.y0, Cb, windows)
        with np.errstate(all="ignore"):  # rows that did not cross are NaN and not used
            _, J, P = _at_crossing(rec[:, 0].T, rec[:, 1].T)
        if kc[0] < 0:
            # the lane kernel (fast-math) and the scalar evaluation disagree about the base's
            # lift-off: F_v grazes zero in the unweighting phase, or the crossing is on the
            # last grid point, which the lanes do not evaluate. Serial differences instead.
            log.warning("fd_gradients: no lift-off of the base trajectory on the lanes; "
                        "serial forward differences at this point")
            return self._serial_fd(z, h)
        gJ, gP = np.zeros(n), np.zeros(n)
        ok = kc[1:] >= 0
        gJ[ok] = (J[1:][ok] - J[0]) / h[ok]
        gP[ok] = (P[1:][ok] - P[0]) / h[ok]
        bad = np.flatnonzero(kc[1:] == -1)
        if bad.size:
            log.warning("fd_gradients: %d perturbed trajectories did not lift off (variables "
                        "%s); their columns are zero", bad.size, bad[:10].tolist())
        return gJ, gP

    def _serial_fd(self, z: np.ndarray, h: np.ndarray):
        """Forward differences by one scalar evaluation per variable (steps h given)."""
        J0, P0, _, _ = self.evaluate(z)
        gJ, gP = np.zeros(z.size), np.zeros(z.size)
        for i in range(z.size):
            zp = z.copy()
            zp[i] += h[i]
            J, P, _, _ = self.evaluate(zp)
            if np.isfinite(J):
                gJ[i], gP[i] = (J - J0) / h[i], (P - P0) / h[i]
        return gJ, gP


def _at_crossing(before: np.ndarray, after: np.ndarray):
    """(s, J, P) where F_v crosses zero between two grid points whose signal rows (F_v/BW,
    Eq. 33 height, penalty) are ``before`` and ``after``: the fraction s of the step, and the
    height and the penalty interpolated linearly there (works column-wise on arrays)."""
    s = before[0] / (before[0] - after[0])
    return s, before[1] + s * (after[1] - before[1]), before[2] + s * (after[2] - before[2])


class _LinearControls:
    """c_k = [W_k A, W_{k+1} A, T/N] for nodal values A (nodes, nu) = z reshaped muscle after
    muscle (Eq. 24) and hat weights W (N + 1, nodes) (Eq. 23 in normalised time, Eq. 21)."""

    def __init__(self, W: np.ndarray, nu: int, nodes: int, steps: int) -> None:
        self.W, self.nu, self.nodes, self.steps = W, nu, nodes, steps

    def _A(self, z: np.ndarray) -> np.ndarray:
        return z[:self.nu * self.nodes].reshape(self.nu, self.nodes).T

    def values(self, z: np.ndarray) -> np.ndarray:
        U = self.W @ self._A(z)  # (N + 1, nu)
        return np.column_stack([U[:-1], U[1:], np.full(self.steps, z[-1] / self.steps)])

    def vjp(self, z: np.ndarray, Cbar: np.ndarray) -> np.ndarray:
        """z̄ for the adjoint C̄ of the first len(Cbar) steps (the rest zero)."""
        n, nu = Cbar.shape[0], self.nu
        Abar = self.W[:n].T @ Cbar[:, :nu] + self.W[1:n + 1].T @ Cbar[:, nu:2 * nu]
        return np.append(Abar.T.ravel(), Cbar[:, -1].sum() / self.steps)

    def columns(self, z: np.ndarray):
        """For each z_i: (rows k, columns j, values) of the nonzeros of ∂c/∂z_i."""
        out = []
        for i in range(self.nu):
            for j in range(self.nodes):
                ka = np.flatnonzero(self.W[:-1, j])
                kb = np.flatnonzero(self.W[1:, j])
                out.append((np.concatenate([ka, kb]),
                            np.concatenate([np.full(ka.size, i), np.full(kb.size, self.nu + i)]),
                            np.concatenate([self.W[ka, j], self.W[kb + 1, j]])))
        k = np.arange(self.steps)
        out.append((k, np.full(self.steps, 2 * self.nu), np.full(self.steps, 1.0 / self.steps)))
        return out


class _CasadiControls:
    """Any control map z -> C (N, nc) built in casadi (the switching parameterisation)."""

    def __init__(self, z, Cm, steps: int, nc: int) -> None:
        import casadi as ca

        self.steps = steps
        self.f = ca.Function("liftoff_controls", [z], [Cm])
        Cbar = ca.MX.sym("Cbar", steps, nc)
        self.f_vjp = ca.Function("liftoff_controls_vjp", [z, Cbar],
                                 [ca.jtimes(ca.vec(Cm), z, ca.vec(Cbar), True)])
        self.f_jac = ca.Function("liftoff_controls_jac", [z], [ca.jacobian(ca.vec(Cm), z)])

    def values(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(self.f(z), float)

    def vjp(self, z: np.ndarray, Cbar: np.ndarray) -> np.ndarray:
        full = np.zeros((self.steps, Cbar.shape[1]))
        full[:Cbar.shape[0]] = Cbar
        return np.asarray(self.f_vjp(z, full), float).ravel()

    def columns(self, z: np.ndarray):
        Jc = self.f_jac(z).tocsc()
        out = []
        for i in range(Jc.shape[1]):
            lo, hi = Jc.indptr[i], Jc.indptr[i + 1]
            idx = np.asarray(Jc.indices[lo:hi], int)
            val = np.asarray(Jc.data[lo:hi], float)
            idx, val = idx[val != 0], val[val != 0]  # structural zeros
            out.append((idx % self.steps, idx // self.steps, val))  # vec is column-major
        return out


def solve_liftoff(model, z0: np.ndarray, *, nodes: int = 21, steps: int = 4200,
                  kind: str = "linear", first_on: tuple[bool, ...] | None = None,
                  horizon_bounds: tuple[float, float] = (0.3, 2.0), max_iter: int = 200,
                  epsilon: float = PATH_EPSILON, verbose: bool = True, ftol: float = 1e-7,
                  checkpoint: str | None = None, resume: bool = False,
                  shooting: LiftoffShooting | None = None, gradient: str = "exact",
                  ) -> tuple[LiftoffResult, LiftoffShooting]:
    """Maximise the lift-off height (Eq. 33 at the F_v = 0 event) by SLSQP with exact gradients.

    z0 = [controls, T] (see :class:`LiftoffShooting`). Constraints: the scaled path-constraint
    integral (joint ranges, friction) up to lift-off ≤ ``epsilon``; switching times ordered. Bounds:
    0 ≤ u ≤ 1 (Eq. 34), T in ``horizon_bounds``. Trial points that do not lift off within T are
    rejected (a large objective, so the line search shortens the step: Fig. 1 step 6).

    ``checkpoint``: every evaluation and gradient is appended (fsync'ed) to a cache and every
    iteration to a JSON file (:class:`musclesim.ocp.checkpoint.Checkpoint`); ``resume`` replays
    the cache, so the deterministic SLSQP retraces the interrupted run without integrating and
    continues where it stopped. ``shooting`` reuses an already compiled map.

    ``gradient="exact"``: one reverse sweep (:meth:`LiftoffShooting.gradients`);
    ``gradient="fd"``: forward differences, as the paper (Fig. 1, step 4), integrated together
    on SIMD lanes (:meth:`LiftoffShooting.fd_gradients`).
    """
    if gradient not in ("exact", "fd"):
        raise ValueError(f"gradient must be 'exact' or 'fd', got '{gradient}'")
    from scipy.optimize import minimize

    from ..ocp.checkpoint import Checkpoint, zkey

    if shooting is None:
        sh = LiftoffShooting(model, nodes=nodes, steps=steps, kind=kind, first_on=first_on)
    else:  # reuse a compiled shooting map (the horizon T is an input, so stages can share it)
        sh = shooting
        if (sh.nodes, sh.steps, sh.kind) != (nodes, steps, kind):
            raise ValueError("shooting= was built for other nodes/steps/kind")
    nfev0, ngev0 = sh.nfev, sh.ngev  # counts of this solve only, when the map is shared
    cache: dict[bytes, tuple] = {}
    t0 = time.perf_counter()
    history: list[dict] = []
    ck = None
    if checkpoint is not None:
        import hashlib

        files = [model.description.file, model.description.urdf,
                 model.description.muscles_file, model.description.path_points_file]
        digest = hashlib.sha256(b"".join(open(f, "rb").read() for f in files)).hexdigest()
        header = {"problem": {"model_sha256": digest, "kind": kind, "nodes": nodes,
                              "first_on": list(first_on or ())},
                  "settings": {"steps": steps, "horizon_bounds": list(horizon_bounds),
                               "gradient": gradient,
                               "epsilon": epsilon, "ftol": ftol, "max_iter": max_iter},
                  "nz": int(np.size(z0)), "z0hat": np.asarray(z0, float).tolist()}
        ck = Checkpoint(checkpoint, header)
        ck.start(resume=resume)

    def point(z):
        key = np.asarray(z, float).tobytes()
        if key not in cache:
            rec = ck.evaluations.get(zkey(z)) if ck is not None else None
            if rec is not None:
                J, P, tlo, O = rec["J"], rec["P"], rec["tlo"], None
            else:
                J, P, tlo, O = sh.evaluate(z)
                if ck is not None:
                    ck.add_evaluation(zkey(z), {"J": J, "P": P, "tlo": tlo})
            cache.clear()
            cache[key] = (J, P, tlo, O, None)
        return cache[key]

    def grads(z):
        key = np.asarray(z, float).tobytes()
        J, P, tlo, O, G = point(z)
        if G is None and np.isfinite(J):
            rec = ck.gradients.get(zkey(z)) if ck is not None else None
            if rec is not None:
                G = (np.asarray(rec["gJ"]), np.asarray(rec["gP"]))
            else:
                if gradient == "fd":
                    G = sh.fd_gradients(z)
                else:
                    if O is None:
                        O = sh.evaluate(z)[3]
                    G = sh.gradients(z, O)
                if ck is not None:
                    ck.add_gradient(zkey(z), {"gJ": G[0].tolist(), "gP": G[1].tolist()})
            cache[key] = (J, P, tlo, O, G)
        return G

    def fun(z):
        J = point(z)[0]
        return -J if np.isfinite(J) else 1e3

    def jac(z):
        G = grads(z)
        return -G[0] if G is not None else np.zeros_like(z)

    cons = [{"type": "ineq",
             "fun": lambda z: np.array([epsilon - min(point(z)[1], 1e3)]),
             "jac": lambda z: (-(grads(z)[1]) if grads(z) is not None
                               else np.zeros_like(z))[None, :]}]
    nz = sh.n_ctrl + 1
    if kind == "switching":  # s1 <= s2 for every muscle
        A = np.zeros((model.nu, nz))
        for i in range(model.nu):
            A[i, 2 * i], A[i, 2 * i + 1] = -1.0, 1.0
        cons.append({"type": "ineq", "fun": lambda z: A @ z, "jac": lambda z: A})
    it = [0]

    def cb(z):
        it[0] += 1
        J, P, tlo, _, _ = point(z)
        rec = {"iteration": it[0], "J": J, "penalty": P, "liftoff_time": tlo,
               "horizon": float(z[-1]), "elapsed": time.perf_counter() - t0}
        history.append(rec)
        if ck is not None:
            ck.add_iteration({**rec, "z": np.asarray(z, float).tolist()})
        msg = (f"iter {it[0]:4d}  J = {J:.6f} m  path violation = {P:.2e}  t_lo = {tlo:.4f} s"
               f"  T = {z[-1]:.4f} s  elapsed = {rec['elapsed']:7.2f} s")
        log.info(msg)
        if verbose:
            print(msg, flush=True)

    bounds = [(0.0, 1.0)] * sh.n_ctrl + [horizon_bounds]
    z0 = np.clip(np.asarray(z0, float), [b[0] for b in bounds], [b[1] for b in bounds])
    try:
        res = minimize(fun, z0, jac=jac, method="SLSQP", bounds=bounds, constraints=cons,
                       callback=cb, options={"maxiter": max_iter, "ftol": ftol})
    finally:
        if ck is not None:
            ck.close()
    J, P, tlo, _, _ = point(res.x)
    ok = np.isfinite(J) and P <= epsilon + VIOLATION_TOL
    result = LiftoffResult(z=res.x, horizon=float(res.x[-1]), nodes=nodes, J=J,
                           liftoff_time=tlo, penalty=P, success=bool(res.success) and ok,
                           message=str(res.message), nit=it[0], nfev=sh.nfev - nfev0,
                           ngev=sh.ngev - ngev0,
                           wall_time=time.perf_counter() - t0, history=history)
    return result, sh


def liftoff_trajectory(model, sh: LiftoffShooting, z: np.ndarray):
    """States and controls from t = 0 to the lift-off event (the crossing state interpolated)."""
    from ..results.trajectory import Trajectory

    X, U = (np.asarray(v, float) for v in sh.states(z))
    J, P, tlo, O = sh.evaluate(z)
    k, s = sh._crossing(O)
    h = float(z[-1]) / sh.steps
    t = np.arange(k) * h
    x_lo = X[:, k - 1] + s * (X[:, k] - X[:, k - 1])
    u_lo = U[:, k - 1]
    return Trajectory(np.append(t, tlo), np.column_stack([X[:, :k], x_lo]).T,
                      np.column_stack([U[:, :k], u_lo]).T, model.state_names,
                      model.control_names, events={"liftoff": tlo})
