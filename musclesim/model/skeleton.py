"""The rigid-body skeleton, through Pinocchio (paper Eq. 29: A(θ), B(θ)θ̇², C(θ)).

Joint-space form: M(q) q̈ + C(q, q̇) q̇ + g(q) = τ, with M from CRBA, C q̇ + g from RNEA and forward
dynamics from ABA. Because the coordinates are relative joint angles, the generalised forces on
ankle/knee/hip are the joint torques themselves, so the paper's matrix D is the identity.

The paper writes Eq. 29 in segment angles θ1..θ4 (Fig. 2). :func:`segment_angles` and
:func:`anatomical_angles` convert (assets/README.md §1): θ1 = θ1(0) + q0, θ2 = 90° + q0 + q1,
θ3 = θ2 + q2, θ4 = θ3 + q3. The paper's A(θ), B(θ), C(θ) follow from M, C, g by the linear map
q = T θ + const (see :meth:`Skeleton.segment_space_dynamics`).
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelFileError

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class BodyPoint:
    """A point fixed in a link frame, registered as a Pinocchio operational frame."""

    link: str
    xyz: tuple[float, float, float]
    frame_id: int


class _Said:
    text = ""


@contextmanager
def _captured_stderr():
    """Collect what C++ code writes to file descriptor 2 (urdfdom's console messages)."""
    said = _Said()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            said.text = tmp.read().decode("utf-8", "replace")


class Skeleton:
    """Pinocchio model of a planar serial chain built from a URDF.

    The :class:`pinocchio.Model` is constant after construction; the :class:`pinocchio.Data`
    is a private scratch workspace (not thread-safe: use one Skeleton per thread/process).
    """

    def __init__(self, urdf: str, *, gravity: float = 9.81) -> None:
        try:
            with _captured_stderr() as said:
                model = pin.buildModelFromUrdf(str(urdf))
        except Exception as exc:  # Pinocchio raises RuntimeError/ValueError on bad URDFs
            raise ModelFileError(str(urdf), f"Pinocchio cannot build the model: {exc}") from None
        if "error" in said.text.lower():  # urdfdom prints some errors and goes on
            raise ModelFileError(str(urdf), "Pinocchio's URDF parser reports: "
                                 + " ".join(said.text.split()), valid="a URDF urdfdom reads "
                                 "without errors")
        model.gravity.linear = np.array([0.0, 0.0, -gravity])
        for jid in range(1, model.njoints):
            if model.joints[jid].nq != 1 or model.parents[jid] != jid - 1:
                raise ModelFileError(str(urdf), f"joint '{model.names[jid]}' is not a revolute "
                                     "joint of a serial chain", field="joint",
                                     valid="a serial chain of revolute joints")
        self.urdf = str(urdf)
        self.model = model
        self.gravity = gravity
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.nq = model.nq
        self._body_frames = {f.name: i for i, f in enumerate(model.frames)
                             if f.type == pin.FrameType.BODY}
        self.link_names: tuple[str, ...] = tuple(self._body_frames)
        self.total_mass = float(sum(model.inertias[i].mass for i in range(model.njoints)))
        self._points: dict[tuple[str, tuple[float, float, float]], BodyPoint] = {}
        self._data = model.createData()

    # --- points on bodies ------------------------------------------------------------------
    def add_point(self, link: str, xyz: tuple[float, float, float]) -> BodyPoint:
        """Register a point fixed in ``link`` (coincident points share one frame)."""
        key = (link, tuple(float(v) for v in xyz))
        if key in self._points:
            return self._points[key]
        if link not in self._body_frames:
            raise KeyError(f"unknown link '{link}'")
        parent = self.model.frames[self._body_frames[link]]
        placement = parent.placement * pin.SE3(np.eye(3), np.asarray(key[1]))
        name = f"pt{len(self._points)}@{link}"
        frame = pin.Frame(name, parent.parentJoint, self._body_frames[link], placement,
                          pin.FrameType.OP_FRAME)
        fid = self.model.addFrame(frame)
        self._data = self.model.createData()
        bp = BodyPoint(link, key[1], fid)
        self._points[key] = bp
        return bp

    # --- dynamics --------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) by CRBA (symmetrised)."""
        M = pin.crba(self.model, self._data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """g(q) = ∂V/∂q (paper's −C(θ) in joint space)."""
        return pin.computeGeneralizedGravity(self.model, self._data, np.asarray(q, float)).copy()

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ + g(q) by RNEA with q̈ = 0."""
        return pin.nonLinearEffects(self.model, self._data, np.asarray(q, float),
                                    np.asarray(qd, float)).copy()

    def coriolis_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ (the paper's −B(θ)θ̇² in joint space)."""
        return self.nonlinear_effects(q, qd) - self.gravity_torque(q)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """τ = M q̈ + C q̇ + g by RNEA."""
        return pin.rnea(self.model, self._data, np.asarray(q, float), np.asarray(qd, float),
                        np.asarray(qdd, float)).copy()

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """q̈ = M⁻¹(τ − C q̇ − g) by ABA (Eq. 29)."""
        return pin.aba(self.model, self._data, np.asarray(q, float), np.asarray(qd, float),
                       np.asarray(tau, float)).copy()

    # --- centre of mass --------------------------------------------------------------------
    def center_of_mass(self, q, qd=None, qdd=None):
        """Whole-body COM position (3,), and velocity and acceleration when qd (and qdd) given."""
        q = np.asarray(q, float)
        if qd is None:
            return pin.centerOfMass(self.model, self._data, q).copy()
        if qdd is None:
            pin.centerOfMass(self.model, self._data, q, np.asarray(qd, float))
            return self._data.com[0].copy(), self._data.vcom[0].copy()
        pin.centerOfMass(self.model, self._data, q, np.asarray(qd, float), np.asarray(qdd, float))
        return self._data.com[0].copy(), self._data.vcom[0].copy(), self._data.acom[0].copy()

    def segment_coms(self, q) -> dict[str, np.ndarray]:
        """World position of each link's COM."""
        pin.forwardKinematics(self.model, self._data, np.asarray(q, float))
        out = {}
        for jid in range(1, self.model.njoints):
            name = self.model.names[jid]
            out[name] = self._data.oMi[jid].act(self.model.inertias[jid].lever).copy()
        return out

    # --- kinematics ------------------------------------------------------------------------
    def placements(self, q) -> dict[str, np.ndarray]:
        """World placement (4×4 homogeneous) of every link frame, for drawing."""
        pin.framesForwardKinematics(self.model, self._data, np.asarray(q, float))
        return {n: self._data.oMf[f].homogeneous.copy() for n, f in self._body_frames.items()}

    def points_and_jacobians(self, q, points: list[BodyPoint]):
        """World positions (k, 3) and linear Jacobians (k, 3, nq) of registered points."""
        q = np.asarray(q, float)
        pin.computeJointJacobians(self.model, self._data, q)
        pin.updateFramePlacements(self.model, self._data)
        pos = np.empty((len(points), 3))
        jac = np.empty((len(points), 3, self.nq))
        for k, p in enumerate(points):
            pos[k] = self._data.oMf[p.frame_id].translation
            jac[k] = pin.getFrameJacobian(self.model, self._data, p.frame_id, _LWA)[:3]
        return pos, jac

    def point_positions(self, q, points: list[BodyPoint]) -> np.ndarray:
        """World positions (k, 3) of registered points."""
        pin.framesForwardKinematics(self.model, self._data, np.asarray(q, float))
        return np.array([self._data.oMf[p.frame_id].translation for p in points])


# --- angle conventions (assets/README.md §1) ---------------------------------------------------
THETA1_0 = np.arctan2(0.04468, 0.13220)  # foot line MTP->ankle slope of the default model (rad)


def segment_angles(q: np.ndarray, theta1_0: float = THETA1_0) -> np.ndarray:
    """Paper segment angles θ1..θ4 (Fig. 2), rad, from joint angles q (..., 4)."""
    q = np.asarray(q, float)
    t1 = theta1_0 + q[..., 0]
    t2 = np.pi / 2 + q[..., 0] + q[..., 1]
    t3 = t2 + q[..., 2]
    t4 = t3 + q[..., 3]
    return np.stack([t1, t2, t3, t4], axis=-1)


def joint_angles_from_segments(theta: np.ndarray, theta1_0: float = THETA1_0) -> np.ndarray:
    """Inverse of :func:`segment_angles`."""
    th = np.asarray(theta, float)
    q0 = th[..., 0] - theta1_0
    q1 = th[..., 1] - np.pi / 2 - q0
    return np.stack([q0, q1, th[..., 2] - th[..., 1], th[..., 3] - th[..., 2]], axis=-1)


def anatomical_angles(q: np.ndarray, theta1_0: float = THETA1_0) -> np.ndarray:
    """Fig. 3 caption angles (ankle, knee, hip), rad; π = full extension (ankle: plantarflexed).

    hip = π + θ3 − θ4, knee = π − θ2 + θ3, ankle = π + θ1 − θ2 (our reading; the caption prints
    π − θ1 + θ2, which equals 2π minus this: assets/README.md §1).
    """
    th = segment_angles(q, theta1_0)
    ankle = np.pi + th[..., 0] - th[..., 1]
    knee = np.pi - th[..., 1] + th[..., 2]
    hip = np.pi + th[..., 2] - th[..., 3]
    return np.stack([ankle, knee, hip], axis=-1)
