"""Rigid-body dynamics of a kinematic tree read from a ``pin.Model``, on numbers or symbols.

:class:`Multibody` takes the tree of a Pinocchio model (parents, joint placements, link
inertias, joint types and their ``idx_q``/``idx_v``) and evaluates, with the recursive
algorithms of Featherstone, *Rigid Body Dynamics Algorithms* (Springer, 2008):

- inverse dynamics by the recursive Newton-Euler algorithm (RNEA, §5.3, Table 5.1),
- the joint-space inertia matrix by the composite-rigid-body algorithm (CRBA, §6.2, Table 6.2),
- forward dynamics by the articulated-body algorithm (ABA, §7.3, Table 7.1),

plus forward kinematics, frame placements, the centre of mass and point Jacobians. Every method
accepts numpy numbers (and returns floats in numpy arrays) or casadi ``SX``/``MX`` symbols (and
returns expressions of that class), through :mod:`musclesim.multibody.spatial`'s backends: the
same code is the numeric model and its casadi twin.

Quantities are those of Pinocchio: body velocities and accelerations are spatial motions in each
joint's own frame, the configuration and velocity vectors follow each joint's Pinocchio
convention (see :data:`SUPPORTED_JOINTS`), gravity is ``model.gravity`` and external forces are
given per joint in the joint's frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ..errors import ModelFileError, UsageError
from .spatial import (
    Array,
    Backend,
    Placement,
    RigidInertia,
    backend_of,
    compose,
    crf,
    crm,
    force_act,
    inertia_to_parent,
    motion_act_inv,
    placement,
    quaternion_rotation,
    rotation_about,
)

_E = np.eye(3)

#: The joint types of Pinocchio this module evaluates, with their configuration conventions.
SUPPORTED_JOINTS: dict[str, str] = {
    "JointModelRX": "revolute about x (nq = nv = 1)",
    "JointModelRY": "revolute about y",
    "JointModelRZ": "revolute about z",
    "JointModelRevoluteUnaligned": "revolute about a unit axis",
    "JointModelRUBX": "unbounded revolute about x (q = cos, sin; nv = 1)",
    "JointModelRUBY": "unbounded revolute about y",
    "JointModelRUBZ": "unbounded revolute about z",
    "JointModelRevoluteUnboundedUnaligned": "unbounded revolute about a unit axis",
    "JointModelPX": "prismatic along x",
    "JointModelPY": "prismatic along y",
    "JointModelPZ": "prismatic along z",
    "JointModelPrismaticUnaligned": "prismatic along a unit axis",
    "JointModelTranslation": "3-D translation (nq = nv = 3)",
    "JointModelPlanar": "planar x, y, θ about z (q = x, y, cos θ, sin θ; nv = 3, local velocity)",
    "JointModelSpherical": "spherical (q = quaternion x, y, z, w; nv = 3, local angular velocity)",
    "JointModelFreeFlyer": "free-flyer (q = position, quaternion x, y, z, w; nv = 6, local "
                           "velocity [v; ω])",
}


def _column(k: int) -> np.ndarray:
    S = np.zeros((6, 1))
    S[k, 0] = 1.0
    return S


def _revolute(axis: np.ndarray, unbounded: bool):
    S = np.concatenate([np.zeros(3), axis])[:, None]
    if unbounded:
        def transform(qj, xp):
            return rotation_about(axis, qj[0], qj[1], xp), None
    else:
        def transform(qj, xp):
            return rotation_about(axis, xp.cos(qj[0]), xp.sin(qj[0]), xp), None
    return (2 if unbounded else 1), 1, S, transform


def _prismatic(axis: np.ndarray):
    S = np.concatenate([axis, np.zeros(3)])[:, None]

    def transform(qj, xp):
        return None, xp.const(axis) * qj[0]
    return 1, 1, S, transform


def _translation():
    def transform(qj, xp):
        return None, qj[0:3]
    return 3, 3, np.vstack([np.eye(3), np.zeros((3, 3))]), transform


def _planar():
    def transform(qj, xp):
        c, s = qj[2], qj[3]
        return (xp.matrix([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                xp.vcat([qj[0:2], xp.zeros(1)]))
    return 4, 3, np.hstack([_column(0), _column(1), _column(5)]), transform


def _spherical():
    def transform(qj, xp):
        return quaternion_rotation(qj[0], qj[1], qj[2], qj[3], xp), None
    return 4, 3, np.vstack([np.zeros((3, 3)), np.eye(3)]), transform


def _free_flyer():
    def transform(qj, xp):
        return quaternion_rotation(qj[3], qj[4], qj[5], qj[6], xp), qj[0:3]
    return 7, 6, np.eye(6), transform


def _joint_kind(jmodel, neutral: np.ndarray):
    """(nq, nv, S, transform) of a Pinocchio joint model, or None when unsupported.

    Every supported joint has a motion subspace S that is constant in the joint's child frame
    and no velocity-product term (Featherstone's c_J = Ṡ q̇ = 0, §4.4): the velocity of each
    multi-DoF joint is taken in the child frame, as Pinocchio does."""
    name = jmodel.shortname()
    axes = {"X": _E[0], "Y": _E[1], "Z": _E[2]}
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return _revolute(axes[name[-1]], False)
    if name in ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"):
        return _revolute(axes[name[-1]], True)
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return _prismatic(axes[name[-1]])
    if name in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned",
                "JointModelPrismaticUnaligned"):
        # the axis is the joint's motion subspace, as Pinocchio evaluates it (not every
        # unaligned joint exposes ``axis`` to Python)
        jdata = jmodel.createData()
        jmodel.calc(jdata, neutral)
        S = np.array(jdata.S, dtype=float).reshape(6)
        prismatic = name == "JointModelPrismaticUnaligned"
        axis = S[0:3] if prismatic else S[3:6]
        axis = axis / np.linalg.norm(axis)
        if prismatic:
            return _prismatic(axis)
        return _revolute(axis, name == "JointModelRevoluteUnboundedUnaligned")
    makers: dict[str, Callable] = {"JointModelTranslation": _translation,
                                   "JointModelPlanar": _planar,
                                   "JointModelSpherical": _spherical,
                                   "JointModelFreeFlyer": _free_flyer}
    return makers[name]() if name in makers else None


@dataclass(frozen=True)
class Joint:
    """One joint of the tree, joint ``id`` of the Pinocchio model."""

    id: int
    name: str
    type: str  # Pinocchio's shortname
    parent: int
    idx_q: int
    idx_v: int
    nq: int
    nv: int
    #: motion subspace in the child frame, 6 × nv ([lin; ang] rows)
    S: np.ndarray
    #: placement of the joint in its parent joint's frame, (R, p)
    placement: Placement
    _transform: Callable

    @property
    def q_slice(self) -> slice:
        return slice(self.idx_q, self.idx_q + self.nq)

    @property
    def v_slice(self) -> slice:
        return slice(self.idx_v, self.idx_v + self.nv)

    def transform(self, qj, xp: Backend) -> tuple[Array | None, Array | None]:
        """The joint's own motion jMc(q) as (R, p); None for an identity rotation or a zero
        translation (so that neither costs an operation)."""
        return self._transform(qj, xp)


class _Constants:
    """A model's numeric constants in one backend."""

    def __init__(self, mb: Multibody, xp: Backend) -> None:
        self.S = [None] + [xp.const(j.S) for j in mb.joints[1:]]
        self.placements = [None] + [(xp.const(j.placement[0]), xp.const(j.placement[1]))
                                    for j in mb.joints[1:]]
        self.inertias = [I.in_backend(xp) for I in mb.inertias]
        self.gravity = xp.const(mb.gravity_motion)
        self.frames = [(xp.const(R), xp.const(p)) for R, p in mb.frame_offsets]


class Multibody:
    """The dynamics of the kinematic tree of a ``pin.Model``, generic over numpy numbers and
    casadi symbols.

    Built once from the model (its joints are checked against :data:`SUPPORTED_JOINTS`: any
    other type raises :class:`~musclesim.errors.ModelFileError`); the methods take ``q``
    (model.nq), ``v`` and ``a`` (model.nv) as numpy arrays or as casadi ``SX``/``MX`` columns.
    ``source`` names the model's file in error messages (default: the model's name)."""

    def __init__(self, model, source: str | None = None) -> None:
        self.model = model
        self.source = source or (model.name or "pinocchio model")
        self.nq, self.nv, self.njoints = int(model.nq), int(model.nv), int(model.njoints)
        joints: list[Joint | None] = [None]
        neutral = pin.neutral(model)
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            kind = _joint_kind(jm, neutral)
            if kind is None:
                raise ModelFileError(
                    self.source, f"joint '{model.names[jid]}' has the type {jm.shortname()}, "
                    "which musclesim.multibody does not evaluate", field="joint",
                    valid=", ".join(SUPPORTED_JOINTS))
            nq, nv, S, transform = kind
            parent = int(model.parents[jid])
            if not 0 <= parent < jid:
                raise ModelFileError(self.source, f"joint '{model.names[jid]}': its parent "
                                     f"{parent} does not precede it", field="joint")
            if (nq, nv) != (jm.nq, jm.nv):
                raise ModelFileError(self.source, f"joint '{model.names[jid]}': nq, nv = "
                                     f"{jm.nq}, {jm.nv}, expected {nq}, {nv}", field="joint")
            joints.append(Joint(jid, model.names[jid], jm.shortname(), parent, int(jm.idx_q),
                                int(jm.idx_v), nq, nv, S,
                                placement(model.jointPlacements[jid]), transform))
        self.joints = joints
        self.inertias = [RigidInertia.from_pin(model.inertias[i]) for i in range(model.njoints)]
        self.masses = np.array([float(model.inertias[i].mass) for i in range(model.njoints)])
        self.total_mass = float(self.masses[1:].sum())
        #: gravity's acceleration as a spatial motion [lin; ang] (model.gravity)
        self.gravity_motion = np.array(model.gravity.vector, dtype=float)
        self.frame_names = [f.name for f in model.frames]
        self.frame_parents = [int(f.parentJoint) for f in model.frames]
        #: placement of every frame in its parent joint's frame, (R, p)
        self.frame_offsets = [placement(f.placement) for f in model.frames]
        #: children of every joint
        self.children = [[j.id for j in joints[1:] if j.parent == i]
                         for i in range(model.njoints)]
        self._constants: dict[str, _Constants] = {}

    # --- plumbing -------------------------------------------------------------------------------

    def _const(self, xp: Backend) -> _Constants:
        if xp.name not in self._constants:
            self._constants[xp.name] = _Constants(self, xp)
        return self._constants[xp.name]

    def _inputs(self, extra: Sequence = (), **named) -> tuple[Backend, dict]:
        """The backend of the arguments (and of ``extra`` ones, e.g. external forces) and the
        named vectors in it, their sizes checked."""
        xp = backend_of(*[x for x in named.values() if x is not None],
                        *[getattr(x, "vector", x) for x in extra if x is not None])
        sizes = {"q": self.nq, "v": self.nv, "a": self.nv, "tau": self.nv}
        return xp, {k: (None if x is None else xp.vector(x, sizes[k], k))
                    for k, x in named.items()}

    def _joint_placements(self, q, xp: Backend, c: _Constants) -> list[Placement | None]:
        """λMi(q) = (joint placement) · jMc(q_i) for every joint (index 0: None)."""
        out: list[Placement | None] = [None]
        for j in self.joints[1:]:
            R0, p0 = c.placements[j.id]
            Rj, pj = j.transform(q[j.q_slice], xp)
            R = R0 if Rj is None else R0 @ Rj
            p = p0 if pj is None else R0 @ pj + p0
            out.append((R, p))
        return out

    def _frame_index(self, frame) -> int:
        if isinstance(frame, str):
            if frame not in self.frame_names:
                raise UsageError(f"frame '{frame}' is not in the model")
            return self.frame_names.index(frame)
        fid = int(frame)
        if not 0 <= fid < len(self.frame_names):
            raise UsageError(f"frame {fid}: the model has frames 0..{len(self.frame_names) - 1}")
        return fid

    def _fext(self, f_ext, xp: Backend) -> list:
        if f_ext is None:
            return [None] * self.njoints
        if len(f_ext) != self.njoints:
            raise UsageError(f"f_ext: one force per joint ({self.njoints}, the universe "
                             f"included), got {len(f_ext)}")
        out = []
        for f in f_ext:
            if f is None:
                out.append(None)
            else:
                f = getattr(f, "vector", f)
                out.append(xp.vector(f, 6, "f_ext"))
        return out

    # --- kinematics -----------------------------------------------------------------------------

    def _fk(self, q, xp: Backend, c: _Constants) -> list[Placement]:
        lam = self._joint_placements(q, xp, c)
        oM: list[Placement] = [(xp.const(np.eye(3)), xp.const(np.zeros(3)))]
        for j in self.joints[1:]:
            oM.append(lam[j.id] if j.parent == 0 else compose(oM[j.parent], lam[j.id], xp))
        return oM

    def forward_kinematics(self, q) -> list[Placement]:
        """The placements oMi = (R, p) of every joint frame in the world (index 0 the universe,
        identity), the product of the joint placements and joint motions from the root."""
        xp, x = self._inputs(q=q)
        return self._fk(x["q"], xp, self._const(xp))

    def frame_placement(self, q, frame) -> Placement:
        """oMf = (R, p) of a frame (id or name), any type: body, operational, or a fixed joint
        (Pinocchio merges fixed joints into frames placed relative to their parent joint)."""
        fid = self._frame_index(frame)
        xp, x = self._inputs(q=q)
        c = self._const(xp)
        oM = self._fk(x["q"], xp, c)
        return compose(oM[self.frame_parents[fid]], c.frames[fid], xp)

    def frame_placements(self, q) -> list[Placement]:
        """oMf of every frame of the model, in the model's frame order."""
        xp, x = self._inputs(q=q)
        c = self._const(xp)
        oM = self._fk(x["q"], xp, c)
        return [compose(oM[pj], c.frames[f], xp) for f, pj in enumerate(self.frame_parents)]

    def _ancestors(self, jid: int) -> list[int]:
        out = []
        while jid > 0:
            out.append(jid)
            jid = self.joints[jid].parent
        return out

    def _point_jacobian(self, oM, jid: int, p_world, xp: Backend, c: _Constants) -> Array:
        """∂(ṗ)/∂v of a point fixed to joint jid's body at world position p_world, world axes:
        for each ancestor joint k, the columns oR_k S_lin + (p_k - p) × (oR_k S_ang)
        (the joint's motion subspace carried to the point)."""
        J = xp.zeros(3, self.nv)
        for k in self._ancestors(jid):
            jk = self.joints[k]
            R, p = oM[k]
            S = c.S[k]
            cols = R @ S[0:3, :] + xp.cross(p - p_world, R @ S[3:6, :])
            J = xp.assign(J, slice(0, 3), jk.v_slice, cols)
        return J

    def point_jacobian(self, q, frame, local_point=(0.0, 0.0, 0.0)) -> Array:
        """The 3 × nv Jacobian of the world velocity of a point fixed in a frame (id or name),
        at ``local_point`` in the frame's coordinates, in world axes: Pinocchio's
        ``getFrameJacobian(..., LOCAL_WORLD_ALIGNED)[:3]`` for the frame's origin."""
        fid = self._frame_index(frame)
        xp = backend_of(q, local_point)
        _, x = self._inputs(q=q)
        q = xp.vector(x["q"], self.nq, "q")
        c = self._const(xp)
        oM = self._fk(q, xp, c)
        oMf = compose(oM[self.frame_parents[fid]], c.frames[fid], xp)
        r = xp.vector(local_point, 3, "local_point")
        p = oMf[0] @ r + oMf[1]
        return self._point_jacobian(oM, self.frame_parents[fid], p, xp, c)

    def _check_mass(self) -> None:
        if self.total_mass <= 0:
            raise UsageError("the model has no mass: its centre of mass is undefined")

    def com(self, q) -> Array:
        """Centre of mass of the bodies of joints 1.. in world coordinates,
        Σ m_i (oMi c_i) / Σ m_i (the universe's inertia excluded, as Pinocchio does)."""
        self._check_mass()
        xp, x = self._inputs(q=q)
        c = self._const(xp)
        oM = self._fk(x["q"], xp, c)
        total = 0
        for j in self.joints[1:]:
            R, p = oM[j.id]
            total = total + R @ c.inertias[j.id].h + self.masses[j.id] * p
        return total / self.total_mass

    def com_jacobian(self, q) -> Array:
        """∂(ċ)/∂v, 3 × nv: the mass-weighted mean of the Jacobians of the body COMs."""
        self._check_mass()
        xp, x = self._inputs(q=q)
        c = self._const(xp)
        oM = self._fk(x["q"], xp, c)
        J = 0
        for j in self.joints[1:]:
            m = self.masses[j.id]
            if m == 0:
                continue
            R, p = oM[j.id]
            pc = R @ (c.inertias[j.id].h / m) + p
            J = J + m * self._point_jacobian(oM, j.id, pc, xp, c)
        return J / self.total_mass

    def com_velocity(self, q, v) -> Array:
        """Velocity of the centre of mass in world coordinates, from the body velocities:
        Σ oR_i (m_i v_i + ω_i × h_i) / Σ m_i (v_i, ω_i the body's spatial velocity in its
        frame, h_i its first moment)."""
        self._check_mass()
        xp, x = self._inputs(q=q, v=v)
        c = self._const(xp)
        lam = self._joint_placements(x["q"], xp, c)
        vel = self._velocities(lam, x["v"], xp, c)
        oM = self._fk(x["q"], xp, c)
        total = 0
        for j in self.joints[1:]:
            R = oM[j.id][0]
            vi = vel[j.id]
            total = total + R @ (self.masses[j.id] * vi[0:3]
                                 + xp.cross(vi[3:6], c.inertias[j.id].h))
        return total / self.total_mass

    def _velocities(self, lam, v, xp: Backend, c: _Constants) -> list:
        vel = [xp.zeros(6)]
        for j in self.joints[1:]:
            vJ = c.S[j.id] @ v[j.v_slice]
            vel.append(vJ if j.parent == 0 else motion_act_inv(lam[j.id], vel[j.parent], xp) + vJ)
        return vel

    # --- dynamics -------------------------------------------------------------------------------

    def rnea(self, q, v, a, f_ext: Sequence | None = None) -> Array:
        """Inverse dynamics τ = M(q) a + h(q, v) - Σ Jᵀ f_ext, by the recursive Newton-Euler
        algorithm (Featherstone §5.3, Table 5.1). Outward pass: each body's velocity is its
        parent's carried into its frame plus the joint's S q̇_i; its acceleration the parent's
        plus S q̈_i plus the velocity-product v_i × S q̇_i; gravity enters as the base
        accelerating upwards (a_0 = -g). Each body's net force is then I a + v ×* I v minus
        its external force (``f_ext[i]``, in joint i's frame, as Pinocchio takes it). Inward
        pass: τ_i = S_iᵀ f_i and each body's force is added to its parent's."""
        xp, x = self._inputs(f_ext or (), q=q, v=v, a=a)
        q, v, a = x["q"], x["v"], x["a"]
        c = self._const(xp)
        fext = self._fext(f_ext, xp)
        lam = self._joint_placements(q, xp, c)
        vel = [xp.zeros(6)]
        acc = [-c.gravity]
        f: list = [None] * self.njoints
        for j in self.joints[1:]:
            i, S = j.id, c.S[j.id]
            vJ = S @ v[j.v_slice]
            aJ = S @ a[j.v_slice]
            if j.parent == 0:
                vi = vJ
            else:
                vi = motion_act_inv(lam[i], vel[j.parent], xp) + vJ
            ai = motion_act_inv(lam[i], acc[j.parent], xp) + aJ
            if j.parent != 0:  # a root's velocity is its joint's: v × vJ = 0
                ai = ai + crm(vi, vJ, xp)
            vel.append(vi)
            acc.append(ai)
            inertia = c.inertias[i]
            fi = inertia.mul(ai, xp) + crf(vi, inertia.mul(vi, xp), xp)
            if fext[i] is not None:
                fi = fi - fext[i]
            f[i] = fi
        tau: list = [None] * self.njoints
        for j in reversed(self.joints[1:]):
            i = j.id
            tau[i] = c.S[i].T @ f[i]
            if j.parent != 0:
                f[j.parent] = f[j.parent] + force_act(lam[i], f[i], xp)
        return self._stack(tau, xp)

    def _stack(self, per_joint: list, xp: Backend) -> Array:
        """Per-joint pieces in the order of idx_v, as one vector."""
        order = sorted(self.joints[1:], key=lambda j: j.idx_v)
        if not order:
            return xp.zeros(0)
        return xp.vcat([per_joint[j.id] for j in order])

    def nonlinear_effects(self, q, v) -> Array:
        """h(q, v) = C(q, v) v + g(q): the RNEA at zero acceleration."""
        xp, x = self._inputs(q=q, v=v)
        return self.rnea(x["q"], x["v"], xp.zeros(self.nv))

    def gravity(self, q) -> Array:
        """g(q), the generalised gravity: the RNEA at zero velocity and acceleration."""
        xp, x = self._inputs(q=q)
        z = xp.zeros(self.nv)
        return self.rnea(x["q"], z, z)

    generalized_gravity = gravity  # Pinocchio's name: computeGeneralizedGravity

    def crba(self, q) -> Array:
        """The joint-space inertia matrix M(q), full and symmetric, by the composite-rigid-body
        algorithm (Featherstone §6.2, Table 6.2): the composite inertia of each subtree is
        accumulated inwards (each body's carried to its parent's frame and added); the
        diagonal block of joint i is S_iᵀ Ic_i S_i, and the force F = Ic_i S_i, carried joint
        by joint towards the root, gives the off-diagonal blocks S_jᵀ F for every ancestor j."""
        xp, x = self._inputs(q=q)
        c = self._const(xp)
        lam = self._joint_placements(x["q"], xp, c)
        Ic = list(c.inertias)
        M = xp.zeros(self.nv, self.nv)
        for j in reversed(self.joints[1:]):
            i = j.id
            if j.parent != 0:
                Ic[j.parent] = Ic[j.parent] + Ic[i].transform(lam[i], xp)
        for j in reversed(self.joints[1:]):
            i = j.id
            F = Ic[i].mul(c.S[i], xp)
            block = c.S[i].T @ F
            if j.nv > 1:  # exactly symmetric, as the rest of M
                block = 0.5 * (block + block.T)
            M = xp.assign(M, j.v_slice, j.v_slice, block)
            k = i
            while self.joints[k].parent != 0:
                F = force_act(lam[k], F, xp)
                k = self.joints[k].parent
                jk = self.joints[k]
                block = F.T @ c.S[k]
                M = xp.assign(M, j.v_slice, jk.v_slice, block)
                M = xp.assign(M, jk.v_slice, j.v_slice, block.T)
        return M

    mass_matrix = crba

    def aba(self, q, v, tau, f_ext: Sequence | None = None) -> Array:
        """Forward dynamics q̈ = M⁻¹ (τ - h + Σ Jᵀ f_ext) by the articulated-body algorithm
        (Featherstone §7.3, Table 7.1). Outward pass: velocities, velocity-product
        accelerations c_i = v_i × S q̇_i and bias forces p_i = v_i ×* I v_i - f_ext_i.
        Inward pass: with U = I^A S, D = Sᵀ U and u = τ_i - Sᵀ p^A, the articulated inertia
        and bias force of each body, less what its joint's freedom absorbs
        (I^A - U D⁻¹ Uᵀ; p^A + I^a c + U D⁻¹ u), are carried to the parent and added
        (eqs. 7.38-7.43). Outward pass: a' = (parent's acceleration carried in) + c,
        q̈_i = D⁻¹ (u - Uᵀ a'), a_i = a' + S q̈_i, from a_0 = -g."""
        xp, x = self._inputs(f_ext or (), q=q, v=v, tau=tau)
        q, v, tau = x["q"], x["v"], x["tau"]
        c = self._const(xp)
        fext = self._fext(f_ext, xp)
        lam = self._joint_placements(q, xp, c)
        vel = [xp.zeros(6)]
        cb: list = [None] * self.njoints
        IA: list = [None] * self.njoints
        pA: list = [None] * self.njoints
        for j in self.joints[1:]:
            i, S = j.id, c.S[j.id]
            vJ = S @ v[j.v_slice]
            if j.parent == 0:
                vi, cb[i] = vJ, None
            else:
                vi = motion_act_inv(lam[i], vel[j.parent], xp) + vJ
                cb[i] = crm(vi, vJ, xp)
            vel.append(vi)
            inertia = c.inertias[i]
            IA[i] = inertia.matrix(xp)
            pA[i] = crf(vi, inertia.mul(vi, xp), xp)
            if fext[i] is not None:
                pA[i] = pA[i] - fext[i]
        U: list = [None] * self.njoints
        D: list = [None] * self.njoints
        u: list = [None] * self.njoints
        for j in reversed(self.joints[1:]):
            i, S = j.id, c.S[j.id]
            U[i] = IA[i] @ S
            D[i] = S.T @ U[i]
            u[i] = tau[j.v_slice] - S.T @ pA[i]
            if j.parent != 0:
                Ia = IA[i] - U[i] @ xp.solve(D[i], U[i].T)
                pa = pA[i] + Ia @ cb[i] + U[i] @ xp.solve(D[i], u[i])
                IA[j.parent] = IA[j.parent] + inertia_to_parent(lam[i], Ia, xp)
                pA[j.parent] = pA[j.parent] + force_act(lam[i], pa, xp)
        acc = [-c.gravity]
        qdd: list = [None] * self.njoints
        for j in self.joints[1:]:
            i = j.id
            ai = motion_act_inv(lam[i], acc[j.parent], xp)
            if cb[i] is not None:
                ai = ai + cb[i]
            qdd[i] = xp.solve(D[i], u[i] - U[i].T @ ai)
            acc.append(ai + c.S[i] @ qdd[i])
        return self._stack(qdd, xp)

    forward_dynamics = aba

    # --- casadi Functions -----------------------------------------------------------------------

    def casadi_function(self, which: str, *, cse: bool = True) -> ca.Function:
        """A casadi Function of one quantity built on ``SX`` symbols: ``"rnea"`` (q, v, a),
        ``"aba"`` (q, v, tau), ``"crba"`` (q), ``"nonlinear_effects"`` (q, v), ``"gravity"``
        (q), ``"com"`` (q). ``cse`` merges common subexpressions."""
        return quantity_function(self, which, cse=cse)


def quantity_function(owner, which: str, *, suffix: str = "", q_only: Sequence[str] = (),
                      cse: bool = True) -> ca.Function:
    """``owner``'s quantity ``which`` as a casadi Function on ``SX`` symbols (named ``q``,
    ``v``, ``a`` / ``tau`` plus ``suffix``): rnea (q, v, a), aba (q, v, tau), crba, gravity,
    com (q), nonlinear_effects (q, v), and the methods ``q_only`` of q alone. Shared by
    :class:`Multibody` and :class:`~.coupling.CoupledMultibody` (``suffix="_i"``: independent
    coordinates)."""
    q = ca.SX.sym("q" + suffix, owner.nq)
    v = ca.SX.sym("v" + suffix, owner.nv)
    w_name = ("a" if which == "rnea" else "tau") + suffix
    w = ca.SX.sym(w_name, owner.nv)
    qn, vn = "q" + suffix, "v" + suffix
    table = {
        "rnea": ([q, v, w], [qn, vn, w_name], lambda: owner.rnea(q, v, w)),
        "aba": ([q, v, w], [qn, vn, w_name], lambda: owner.aba(q, v, w)),
        "crba": ([q], [qn], lambda: owner.crba(q)),
        "nonlinear_effects": ([q, v], [qn, vn], lambda: owner.nonlinear_effects(q, v)),
        "gravity": ([q], [qn], lambda: owner.gravity(q)),
        "com": ([q], [qn], lambda: owner.com(q)),
    }
    for name in q_only:
        table[name] = ([q], [qn], lambda name=name: getattr(owner, name)(q))
    if which not in table:
        raise UsageError(f"casadi_function: unknown quantity '{which}'; valid: "
                         + ", ".join(table))
    args, names, build = table[which]
    return ca.Function(which, args, [build()], names, ["out"], {"cse": cse})


# --- functional interface -------------------------------------------------------------------------


def _mb(model) -> Multibody:
    return model if isinstance(model, Multibody) else Multibody(model)


def rnea(model, q, v, a, f_ext: Sequence | None = None) -> Array:
    """τ by the RNEA (:meth:`Multibody.rnea`); ``model`` a ``pin.Model`` or a Multibody."""
    return _mb(model).rnea(q, v, a, f_ext)


def crba(model, q) -> Array:
    """M(q) by the CRBA (:meth:`Multibody.crba`)."""
    return _mb(model).crba(q)


def aba(model, q, v, tau, f_ext: Sequence | None = None) -> Array:
    """q̈ by the ABA (:meth:`Multibody.aba`)."""
    return _mb(model).aba(q, v, tau, f_ext)


__all__ = ["SUPPORTED_JOINTS", "Joint", "Multibody", "aba", "crba", "rnea"]
