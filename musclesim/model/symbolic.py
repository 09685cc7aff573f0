"""The casadi twin of a :class:`~musclesim.model.model.Model`: same physics, symbolic.

Why a twin: the PyPI Pinocchio wheel has no casadi bindings, and the optimiser needs exact
derivatives and fast compiled evaluation of ẋ = f(x, u) (issue 5). The twin evaluates the
rigid-body dynamics of the same Pinocchio model (joint placements, masses, COM levers, inertias
are read from ``pinocchio.Model``) by :class:`musclesim.multibody.Multibody`, Featherstone's
recursive algorithms on casadi symbols (forward kinematics, ABA for q̈ = M⁻¹(τ − h), CRBA for
M), and the muscle physics through the very same functions as the numpy model (``xp=CA``). The
tests check the twin against Pinocchio (M, g, C q̇, ABA) and against ``Model.rhs`` to round-off.

The muscle paths, the heel law and the seat are planar (the x–z plane), so the twin is built for
serial chains of revolute-y joints with identity joint rotations (like the jumper); anything else
raises ModelFileError when the twin is built. (The dynamics alone, :mod:`musclesim.multibody`,
take any tree Pinocchio loads.)
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ModelFileError
from ..multibody import Multibody
from .backend import CA, smooth_casadi
from .musculotendon import TENDON_FORCE_WIDTH, fibre_state, tendon_force_rate
from .wrapping import segment_length

#: Function options: merge common subexpressions (the twin repeats sin/cos of the joint angles
#: in every frame; on the jump step 12 458 -> 7153 instructions, identical results).
CSE = {"cse": True}


class SymbolicModel:
    """casadi Functions of the model: ``rhs(x, u)``, ``grf(x)``, ``com(x)``, ``path(q)``,
    ``seat_reaction(x)``."""

    def __init__(self, model, smoothing: float | None = None) -> None:
        """``smoothing``: None for the exact model; a factor > 0 for the smoothed one (every
        kink of width factor x its documented width,
        :func:`musclesim.model.backend.smooth_casadi`)."""
        self.model = model
        self.smoothing = smoothing
        xp = CA if smoothing is None else smooth_casadi(smoothing)
        pm = model.skeleton.model
        for jid in range(1, pm.njoints):
            if pm.joints[jid].shortname() != "JointModelRY" or not np.allclose(
                    pm.jointPlacements[jid].rotation, np.eye(3)):
                raise ModelFileError(model.skeleton.urdf, f"joint '{pm.names[jid]}': the symbolic "
                                     "twin supports revolute-y joints without rotated origins",
                                     field="joint")
        x = ca.SX.sym("x", model.nx)
        u = ca.SX.sym("u", model.nu)
        s = model.slices
        q, qd = x[s["q"]], x[s["qdot"]]
        a, F = x[s["activation"]], x[s["tendon_force"]]

        # --- kinematics and rigid-body dynamics of the tree (musclesim.multibody: Featherstone's
        # recursive algorithms on the same pin.Model, checked against Pinocchio)
        mb = Multibody(pm, source=str(model.skeleton.urdf))
        oM = mb.forward_kinematics(q)

        def world(jid: int, local) -> tuple:
            R, p = oM[jid]
            w = R @ ca.DM(np.asarray(local, float)) + p
            return w[0], w[2]

        g = model.description.gravity
        mtot = mb.total_mass
        c3 = mb.com(q)
        com = ca.vertcat(c3[0], c3[2])
        self.mass_matrix = ca.Function("M", [q], [mb.crba(q)])
        self.gravity = ca.Function("g", [q], [mb.gravity(q)])

        # --- paths
        pts = {}
        for bp in model.skeleton._points.values():
            fr = pm.frames[bp.frame_id]
            pts[bp.frame_id] = world(fr.parentJoint, fr.placement.translation)
        lengths = []
        ppts = model.paths._points
        wrap_of = {k: (ppts[ic].frame_id, w) for k, ic, w in model.paths._wrap_at}
        k = 0
        for ids in model.paths._idx:
            frames = [ppts[i].frame_id for i in ids]
            L = 0
            for fa, fb in zip(frames[:-1], frames[1:], strict=True):
                (xa, za), (xb, zb) = pts[fa], pts[fb]
                if k in wrap_of:  # musclesim.model.wrapping, exact (C1 where it engages)
                    fc, w = wrap_of[k]
                    L += segment_length((xa, za), (xb, zb), pts[fc], w.radius, w.side, CA)
                else:
                    L += ca.sqrt((xb - xa) ** 2 + (zb - za) ** 2)
                k += 1
            lengths.append(L)
        l_mt = ca.vertcat(*lengths)
        dl = ca.jacobian(l_mt, q)
        r = -dl
        v_mt = dl @ qd
        self.path = ca.Function("path", [q], [l_mt, r])

        # --- forces and accelerations
        c = model.contact_index
        F_pos = xp.relu(F, TENDON_FORCE_WIDTH * model.muscles.F0)
        tau = model.legs * (r.T @ F_pos)  # a slack tendon pushes nothing (Model)
        tau[c] += model.heel.torque(q[c], qd[c], xp)
        if model.passive_moments is not None:  # [passive_joint_moments] enabled
            tau += ca.vertcat(*model.passive_moments.torque(q, xp=xp))
        seat_total = ca.SX.zeros(2)
        if model.seat is not None:  # [seat] enabled: J_kᵀ F_k of every contact point
            for bp in model.seat_points:
                xs, zs = pts[bp.frame_id]
                Jp = ca.jacobian(ca.vertcat(xs, zs), q)
                vp = Jp @ qd
                fx, fz = model.seat.force(xs, zs, vp[0], vp[1], xp)
                Fk = ca.vertcat(fx, fz)
                tau += Jp.T @ Fk
                seat_total += Fk
        self.seat_reaction = ca.Function("seat", [x], [seat_total], ["x"], ["seat"], CSE)
        # the heel spring's torque as the vertical force at the heel point (Model.heel_force)
        hx, hz = pts[model.heel_point.frame_id]
        lever = ca.jacobian(hz, q)[c]
        self.heel_force = ca.Function("heel_force", [x], [
            model.heel.torque(q[c], qd[c], xp) / lever], ["x"], ["F"], CSE)
        qdd = mb.aba(q, qd, tau)
        dF = tendon_force_rate(F, l_mt, v_mt, a, model.muscles, xp=xp)
        da = model.activation.rate(a, u, xp=xp)
        xdot = ca.vertcat(qd, qdd, da, dF)
        Jc = ca.jacobian(com, q)
        vcom = Jc @ qd
        acom = Jc @ qdd + ca.jtimes(vcom, q, qd)
        grf = ca.vertcat(mtot * acom[0], mtot * (acom[1] + g)) - seat_total
        self.rhs = ca.Function("rhs", [x, u], [xdot], ["x", "u"], ["xdot"], CSE)
        self.accelerations = ca.Function("qdd", [x], [qdd])
        self.grf = ca.Function("grf", [x], [grf], ["x"], ["grf"], CSE)
        qdd_in = ca.SX.sym("qdd", model.nq)
        acom_in = Jc @ qdd_in + ca.jtimes(vcom, q, qd)
        self.grf_from_accelerations = ca.Function(
            "grf_qdd", [x, qdd_in],
            [ca.vertcat(mtot * acom_in[0], mtot * (acom_in[1] + g)) - seat_total],
            ["x", "qdd"], ["grf"])
        self.com = ca.Function("com", [x], [com, vcom], ["x"], ["pos", "vel"])
        l_norm = fibre_state(F, l_mt, model.muscles, xp)[3]
        self.fibre_lengths = ca.Function("l_norm", [x], [l_norm], ["x"], ["l_norm"], CSE)
        self.com_acceleration = ca.Function("acom", [x], [acom])
        # Diagonal of ∂ẋ/∂x on the stiff states: activations, tendon forces (each muscle's
        # stiff term is scalar, assets/README.md §6) and the contact hinge's velocity (heel
        # damper). Zeros elsewhere. Used by the semi-implicit Rosenbrock-W scheme.
        stiff = list(range(s["activation"].start, s["tendon_force"].stop))
        stiff.append(s["qdot"].start + c)
        diag = ca.SX.zeros(model.nx)
        for i in stiff:
            diag[i] = ca.jacobian(xdot[i], x[i])
        self.stiff_indices = tuple(stiff)
        self.stiff_diagonal = ca.Function("stiff_diag", [x, u], [diag], ["x", "u"], ["d"], CSE)
        self.nx, self.nu = model.nx, model.nu
        self._x, self._u = x, u

    def validity_rows(self, x, u, *, fibres: bool = True, toe: bool = True,
                      heel_down: bool = False):
        """The path rows g <= 0 of a motion on the ground at (x, u) (casadi expressions):
        :meth:`musclesim.model.limits.ValidityLimits.rows` on this twin's ground force (from
        the accelerations), with the fibre rows (``fibres``) and the toe row (``toe``: the
        toe hinge pushes, F_v minus the heel's force >= 0); ``heel_down`` puts the contact
        hinge q_c <= 0 first (the heel kept on the ground: feet flat)."""
        m, nq = self.model, self.model.nq
        grf = self.grf_from_accelerations(x, self.rhs(x, u)[nq:2 * nq])
        rows = m.limits.rows(x[:nq], grf, m.body_weight,
                             l_norm=self.fibre_lengths(x) if fibres else None,
                             heel=self.heel_force(x) if toe else None)
        return ca.vertcat(*([x[m.contact_index]] if heel_down else []), *rows)

    @property
    def rosenbrock_step(self) -> ca.Function:
        """One Rosenbrock-W step ``(x, u0, u1, h) -> x⁺``
        (:mod:`musclesim.integrate.rosenbrock`)."""
        if getattr(self, "_ros", None) is None:
            from ..integrate.rosenbrock import RosenbrockW2
            from ..integrate.schemes import casadi_namespace

            scheme = RosenbrockW2(diagonal=lambda t, x, u: self.stiff_diagonal(x, u))
            x = ca.SX.sym("x", self.nx)
            u0, u1 = ca.SX.sym("u0", self.nu), ca.SX.sym("u1", self.nu)
            h = ca.SX.sym("h")
            xn = scheme.step(lambda t, x, u: self.rhs(x, u), 0.0, x, [u0, u1], h,
                             casadi_namespace())
            self._ros = ca.Function("rosenbrock_step", [x, u0, u1, h], [xn], CSE)
        return self._ros

    def rhs_numpy(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Evaluate the compiled ẋ on numbers (same call signature as ``Model.rhs``)."""
        return np.asarray(self.rhs(x, u)).ravel()
