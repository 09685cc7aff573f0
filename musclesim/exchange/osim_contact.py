"""Contact spheres on the bodies of an OpenSim skeleton: OpenSim's
``SmoothSphereHalfSpaceForce`` evaluated on the tree of :mod:`musclesim.exchange.osim_skeleton`.

A :class:`SphereContact` is one sphere fixed in a body of an :class:`OsimSkeleton` (the body's
name and the sphere's centre in the body frame, in a :class:`ContactSphere` whose ``frame`` is
the body) against one ground plane (:class:`GroundPlane`, in the skeleton's world: OpenSim's
ground, whose up direction is whatever the file's gravity makes it, +y in the usual models).

At a state (q_i, v_i) in the independent coordinates of :meth:`OsimSkeleton.coupled`
(:func:`sphere_contact_forces`), per sphere, with (R, p) the body frame's placement and r its
centre in the body:

    centre            c = R r + p,            velocity  v_c = J_c(q_i) v_i
    angular velocity  omega = J_w(q_i) v_i    (of the body)
    force, point      (F, P) = ContactSphere.force(c, v_c, omega, plane)
    generalised force tau_i = J_Pᵀ F = J_cᵀ F + J_wᵀ ((P - c) × F)

J_c is :meth:`CoupledMultibody.point_jacobian` at r and J_P that of the contact point as a
point of the sphere's body (J_P = J_c - [P - c]× J_w). The body's angular-velocity Jacobian J_w
comes from point Jacobians alone: for the body's world axes d_k = R e_k,
J(r + e_k) - J(r) = -[d_k]× J_w, and Σ_k d_k × (omega × d_k) = 2 omega, so
J_w = ½ Σ_k [d_k]× (J(r + e_k) - J(r)).

:func:`read_osim_contacts` reads every ``SmoothSphereHalfSpaceForce`` of an .osim file with its
``ContactSphere`` (radius, location, the frame it is attached to: a Body or a
PhysicalOffsetFrame on one) and ``ContactHalfSpace`` (location and orientation in a frame fixed
to ground; the solid is the +x side of its frame, so the plane's outward normal is the frame's
-x axis: orientation (0, 0, -π/2) in ground gives +y).

:func:`sphere_contact_forces` is numpy; :func:`sphere_contact_forces_casadi` builds the same
forces and tau from casadi symbols (for a casadi Function of (q_i, v_i)).

Checked against OpenSim 4.6 in tests/test_osim_contact.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..model.contact_sphere import ContactSphere, GroundPlane
from .osim_skeleton import OsimSkeleton, _euler_xyz, _Reader

#: the SmoothSphereHalfSpaceForce properties read (the ContactSphere field of the same name)
FORCE_PARAMETERS = ("stiffness", "dissipation", "static_friction", "dynamic_friction",
                    "viscous_friction", "transition_velocity", "constant_contact_force",
                    "hertz_smoothing", "hunt_crossley_smoothing")


@dataclass(frozen=True)
class SphereContact:
    """One SmoothSphereHalfSpaceForce: ``sphere`` (its ``frame`` a body of the skeleton, its
    ``location`` the centre in that body's frame) against ``plane`` (fixed in the world).
    ``name`` is the force's; ``applies_force`` its OpenSim ``appliesForce``."""

    name: str
    sphere: ContactSphere
    plane: GroundPlane
    applies_force: bool = True

    @property
    def body(self) -> str:
        return self.sphere.frame


@dataclass
class ContactState:
    """Per sphere (rows in the order of the contacts): world ``centres``, ``velocities``,
    body ``omegas``, ``forces`` on the spheres and contact ``points`` (n × 3 each); ``tau``
    the generalised forces of all of them in the independent coordinates, and ``taus`` each
    sphere's (n × nv). (casadi: :func:`sphere_contact_forces_casadi`.)"""

    centres: np.ndarray
    velocities: np.ndarray
    omegas: np.ndarray
    forces: np.ndarray
    points: np.ndarray
    taus: np.ndarray
    tau: np.ndarray


def _skew(d: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def body_point_kinematics(skeleton: OsimSkeleton, q_i, body: str, local_point
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(position, R, J_point, J_omega) of a point fixed in ``body`` at ``local_point`` (body
    frame): its world position, the body's rotation, the 3 × nv Jacobian of the point's world
    velocity and that of the body's world angular velocity, in the independent coordinates."""
    cm = skeleton.coupled()
    frame = skeleton.body_frames.get(body)
    if frame is None:
        raise ValueError(f"contact: body '{body}' is not a moving body of the skeleton "
                         f"{skeleton.source} (bodies: {', '.join(skeleton.body_frames)})")
    qi = np.asarray(q_i, float)
    r = np.asarray(local_point, float)
    R, p = (np.asarray(x, float) for x in cm.frame_placement(qi, frame))
    J = np.asarray(cm.point_jacobian(qi, frame, r), float)
    Jw = np.zeros_like(J)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        Jk = np.asarray(cm.point_jacobian(qi, frame, r + e), float)
        Jw += 0.5 * _skew(R[:, k]) @ (Jk - J)
    return R @ r + p, R, J, Jw


def sphere_contact_forces(skeleton: OsimSkeleton, contacts: list[SphereContact], q_i, v_i, *,
                          only_applied: bool = True) -> ContactState:
    """Every contact's kinematics, force, contact point and generalised forces at (q_i, v_i)
    (module doc; numpy). Contacts whose ``applies_force`` is False count zero in ``tau``
    (and in their row of ``taus``) unless ``only_applied`` is False."""
    vi = np.asarray(v_i, float)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in
                                         ("c", "v", "w", "F", "P", "tau")}
    for contact in contacts:
        s = contact.sphere
        c, _, Jc, Jw = body_point_kinematics(skeleton, q_i, s.frame, s.location)
        vc, w = Jc @ vi, Jw @ vi
        F, P = (np.asarray(x, float) for x in s.force(c, vc, w, plane=contact.plane))
        tau = Jc.T @ F + Jw.T @ np.cross(P - c, F)
        if only_applied and not contact.applies_force:
            tau = np.zeros_like(tau)
        for key, val in zip(("c", "v", "w", "F", "P", "tau"), (c, vc, w, F, P, tau),
                            strict=True):
            rows[key].append(val)
    nv = skeleton.coupled().nv

    def stack(key: str, width: int) -> np.ndarray:
        return np.array(rows[key]) if rows[key] else np.zeros((0, width))

    taus = stack("tau", nv)
    return ContactState(stack("c", 3), stack("v", 3), stack("w", 3), stack("F", 3),
                        stack("P", 3), taus, taus.sum(axis=0))


def sphere_contact_forces_casadi(skeleton: OsimSkeleton, contacts: list[SphereContact], q_i,
                                 v_i, *, only_applied: bool = True) -> tuple[Any, Any]:
    """(forces, tau) at casadi (q_i, v_i) (SX or MX columns of the independent coordinates):
    ``forces`` the n × 3 matrix of the forces on the spheres, ``tau`` the nv × 1 generalised
    forces, the same equations as :func:`sphere_contact_forces`."""
    import casadi as ca

    from ..model.backend import CA

    cm = skeleton.coupled()
    tau = ca.DM.zeros(cm.nv, 1)
    rows = []
    for contact in contacts:
        s = contact.sphere
        frame = skeleton.body_frames.get(s.frame)
        if frame is None:
            raise ValueError(f"contact: body '{s.frame}' is not a moving body of the "
                             f"skeleton {skeleton.source}")
        r = np.asarray(s.location, float)
        R, p = cm.frame_placement(q_i, frame)
        J = cm.point_jacobian(q_i, frame, r)
        Jw = 0
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            d = R[:, k]
            skew = ca.vertcat(ca.horzcat(0, -d[2], d[1]), ca.horzcat(d[2], 0, -d[0]),
                              ca.horzcat(-d[1], d[0], 0))
            Jw = Jw + 0.5 * (skew @ (cm.point_jacobian(q_i, frame, r + e) - J))
        c = R @ ca.DM(r) + p
        F, P = s.force(c, J @ v_i, Jw @ v_i, plane=contact.plane, xp=CA)
        rows.append(F.T)
        if only_applied and not contact.applies_force:
            continue
        tau = tau + J.T @ F + Jw.T @ ca.cross(P - c, F)
    return (ca.vertcat(*rows) if rows else ca.DM.zeros(0, 3)), tau


# --- reading the .osim file ---------------------------------------------------------------------


def _frame_in(r: _Reader, el) -> tuple[str, pin.SE3]:
    """(body, X_BF) of a contact geometry's socket_frame (the skeleton reader's frames)."""
    return r.frame_pose(r.resolve(el, _text_of(el, "socket_frame"), "socket_frame"))


def _text_of(el, tag: str) -> str | None:
    sub = el.find(tag)
    return None if sub is None or sub.text is None else sub.text.strip()


def read_osim_contacts(path: str | Path, *, stribeck_smoothing: float = 0.0
                       ) -> list[SphereContact]:
    """Every SmoothSphereHalfSpaceForce of the OpenSim 4 file ``path`` (in file order), as
    spheres on bodies against planes in ground (module doc). ``stribeck_smoothing`` is
    :class:`ContactSphere`'s own (not OpenSim's) soft min(r, 1); the default 0 is OpenSim's
    exact law."""
    r = _Reader(Path(path))
    out: list[SphereContact] = []
    seen: set[int] = set()
    for el in r.paths.values():
        if el.tag != "SmoothSphereHalfSpaceForce" or id(el) in seen:
            continue
        seen.add(id(el))
        name = el.get("name") or "SmoothSphereHalfSpaceForce"
        sph = r.resolve(el, _text_of(el, "socket_sphere"), "socket_sphere")
        half = r.resolve(el, _text_of(el, "socket_half_space"), "socket_half_space")
        if sph.tag != "ContactSphere":
            raise r.unsupported(sph, f"as the sphere of '{name}'", "ContactSphere")
        if half.tag != "ContactHalfSpace":
            raise r.unsupported(half, f"as the half space of '{name}'", "ContactHalfSpace")
        body, X_BF = _frame_in(r, sph)
        if body == "ground":
            raise r.error(sph, f"ContactSphere '{sph.get('name')}' is fixed to ground",
                          valid="a sphere on a moving body")
        X_FS = pin.SE3(_euler_xyz(r.vec(sph, "orientation", 3, (0.0, 0.0, 0.0))),
                       r.vec(sph, "location", 3, (0.0, 0.0, 0.0)))
        centre = (X_BF * X_FS).translation
        hbody, X_GH = _frame_in(r, half)
        if hbody != "ground":
            raise r.error(half, f"ContactHalfSpace '{half.get('name')}' is fixed to body "
                          f"'{hbody}'", valid="a half space fixed to ground")
        X = X_GH * pin.SE3(_euler_xyz(r.vec(half, "orientation", 3, (0.0, 0.0, 0.0))),
                           r.vec(half, "location", 3, (0.0, 0.0, 0.0)))
        plane = GroundPlane(point=tuple(X.translation), normal=tuple(-X.rotation[:, 0]))
        params: dict[str, Any] = {}
        for key in FORCE_PARAMETERS:
            if el.find(key) is not None:
                params[key] = r.num(el, key)
        sphere = ContactSphere(name=sph.get("name") or name, frame=body,
                               location=tuple(centre), radius=r.num(sph, "radius", rule="pos"),
                               stribeck_smoothing=stribeck_smoothing, **params)
        out.append(SphereContact(name, sphere, plane, r.flag(el, "appliesForce", True)))
    return out


__all__ = ["FORCE_PARAMETERS", "ContactState", "SphereContact", "body_point_kinematics",
           "read_osim_contacts", "sphere_contact_forces",
           "sphere_contact_forces_casadi"]
