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

OpenSim's older, non-smooth ``HuntCrossleyForce`` (what DynamicJumperModel.osim's feet use):
:func:`read_osim_hunt_crossley` reads each one as a list of :class:`HuntCrossleyContact` (every
``ContactHalfSpace`` × ``ContactSphere`` pair of the geometry its ``ContactParameters`` name);
:func:`hunt_crossley_force` is Simbody's force law for one pair (SimTK::HuntCrossleyForce on
the GeneralContactSubsystem's half-space/sphere contact, as Simbody 3.7/4.x computes it) and
:func:`hunt_crossley_contact_forces` the generalised forces on the skeleton. With surface 1 the
half space and surface 2 the sphere (OpenSim's stiffness k_j, dissipation c_j, friction
coefficients of each surface; n the plane's outward normal, c and R the sphere's centre and
radius, v_c and ω its body's velocity there and angular velocity):

    depth            d = R - (c - p0)·n;     no contact (zero force) unless d > 0
    stiffness        k_j' = k_j^(2/3),  s1 = k_2'/(k_1' + k_2'),  s2 = 1 - s1
                     k = k_1' s1 = k_1' k_2'/(k_1' + k_2'),   c = c_1 s1 + c_2 s2
    contact point    P = c - (R - d/2) n + d (0.5 - s1) n   (half-way into the overlap, moved
                     towards the softer surface)
    Hertz            f_H = 4/3 k d sqrt(R k d)      (= 4/3 k^(3/2) sqrt(R) d^(3/2))
    relative speed   v = v_ground(P) - v_sphere(P) = -(v_c + ω × (P - c)),  v_n = v·n,
                     v_t = v - v_n n   (v_n > 0: the sphere approaches the plane)
    Hunt-Crossley    f = f_H (1 + 1.5 c v_n);  no force at all unless f > 0, else
    normal           f n
    friction         if |v_t| > 0:  μ_s, μ_d, μ_v the harmonic means 2 a b/(a + b) of the
                     surfaces' (0 when both are 0), r = |v_t| / v_tr (transition_velocity),
                     F_t = f (min(r, 1) (μ_d + 2 (μ_s - μ_d)/(1 + r²)) + μ_v |v_t|) v_t/|v_t|

The force on the sphere is F = f n + F_t at P (the ground gets -F). μ(r) peaks at μ_s at
r = 1, not at r = 0 (Simbody's curve). A sphere leaving the plane faster than 1/(1.5 c) inside
the overlap (f <= 0) gets neither a normal nor a friction force: that is what OpenSim 4.6 (its
bundled Simbody 3.9) computes, measured in tests/test_osim_jumper_contact.py; the Simbody
sources of HuntCrossleyForce.cpp in public repositories multiply the friction by f whatever its
sign, which would give a friction force along the sphere's own slip there. No smoothing: the
law has kinks at d = 0, f = 0 and r = 1 and is not for gradient-based optimisation as it stands.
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
    return _contact_state(skeleton, q_i, v_i, [
        (s.sphere.frame, s.sphere.location, s.applies_force,
         lambda c, vc, w, s=s: s.sphere.force(c, vc, w, plane=s.plane)) for s in contacts],
        only_applied)


def _contact_state(skeleton: OsimSkeleton, q_i, v_i, items: list[tuple[str, Any, bool, Any]],
                   only_applied: bool) -> ContactState:
    """The ContactState of ``items`` (body, point in it, whether its force applies, the law
    (c, v_c, w) -> (F, P) in ground): each point's kinematics, force, contact point and
    tau = J_cᵀ F + J_wᵀ ((P - c) × F), zero where the force does not apply (unless
    ``only_applied`` is False)."""
    vi = np.asarray(v_i, float)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("c", "v", "w", "F", "P", "tau")}
    for body, location, applies, law in items:
        c, _, Jc, Jw = body_point_kinematics(skeleton, q_i, body, location)
        vc, w = Jc @ vi, Jw @ vi
        F, P = (np.asarray(x, float) for x in law(c, vc, w))
        tau = Jc.T @ F + Jw.T @ np.cross(P - c, F)
        if only_applied and not applies:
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


def _casadi_body_point(cm, frame: str, local_point, q_i) -> tuple[Any, Any, Any]:
    """(c, J_c, J_w) at casadi q_i: the world position of a point fixed in ``frame`` at
    ``local_point``, the Jacobian of its velocity and that of the frame's angular velocity
    (J_w from point Jacobians, module doc)."""
    import casadi as ca

    r = np.asarray(local_point, float)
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
    return R @ ca.DM(r) + p, J, Jw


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
        c, J, Jw = _casadi_body_point(cm, frame, s.location, q_i)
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


# --- OpenSim's HuntCrossleyForce (non-smooth) ----------------------------------------------

#: the properties of a HuntCrossleyForce::ContactParameters, with OpenSim 4.6's defaults
HUNT_CROSSLEY_PARAMETERS = {"stiffness": 0.0, "dissipation": 0.0, "static_friction": 0.0,
                            "dynamic_friction": 0.0, "viscous_friction": 0.0}
#: OpenSim 4.6's default HuntCrossleyForce transition_velocity [m/s]
HUNT_CROSSLEY_TRANSITION_VELOCITY = 0.01


@dataclass(frozen=True)
class HuntCrossleySurface:
    """One contact geometry's material in a HuntCrossleyForce (its ContactParameters):
    stiffness k [N/m^2], dissipation c [s/m], friction coefficients μ_s, μ_d, μ_v [s/m]."""

    stiffness: float
    dissipation: float = 0.0
    static_friction: float = 0.0
    dynamic_friction: float = 0.0
    viscous_friction: float = 0.0


@dataclass(frozen=True)
class HuntCrossleyContact:
    """One half-space/sphere pair of a HuntCrossleyForce ``name``: the sphere (``sphere``
    its geometry name, ``body`` and ``location`` its centre in that body's frame, ``radius``)
    against the ground ``plane`` (``half_space`` its geometry name), each surface's material,
    the force's ``transition_velocity`` and ``appliesForce``."""

    name: str
    sphere: str
    body: str
    location: tuple[float, float, float]
    radius: float
    half_space: str
    plane: GroundPlane
    plane_material: HuntCrossleySurface
    sphere_material: HuntCrossleySurface
    transition_velocity: float = HUNT_CROSSLEY_TRANSITION_VELOCITY
    applies_force: bool = True


def _harmonic(a: float, b: float) -> float:
    """Simbody's combination of two friction coefficients (0 when both are 0)."""
    return 0.0 if a == 0.0 and b == 0.0 else 2.0 * a * b / (a + b)


def hunt_crossley_force(centre, velocity, omega, radius: float, plane: GroundPlane,
                        plane_material: HuntCrossleySurface,
                        sphere_material: HuntCrossleySurface,
                        transition_velocity: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, P): the force on a sphere of ``radius`` centred at ``centre`` (world) whose body
    point there moves at ``velocity`` with angular velocity ``omega``, and its point of
    application, against a fixed ``plane``: Simbody's HuntCrossleyForce (module docstring).
    Numpy, one contact (3-vectors). Without contact F = 0 and P is the sphere's point nearest
    the plane."""
    c = np.asarray(centre, float)
    vc = np.asarray(velocity, float)
    w = np.zeros(3) if omega is None else np.asarray(omega, float)
    n = np.asarray(plane.normal, float)
    depth = radius - float((c - np.asarray(plane.point, float)) @ n)
    if not depth > 0.0:
        return np.zeros(3), c - radius * n
    k1 = plane_material.stiffness ** (2.0 / 3.0)
    k2 = sphere_material.stiffness ** (2.0 / 3.0)
    s1 = k2 / (k1 + k2)
    s2 = 1.0 - s1
    P = c - (radius - 0.5 * depth) * n + depth * (0.5 - s1) * n
    k = k1 * s1
    damping = plane_material.dissipation * s1 + sphere_material.dissipation * s2
    f_hertz = (4.0 / 3.0) * k * depth * np.sqrt(radius * k * depth)
    v = -(vc + np.cross(w, P - c))  # the plane's point (at rest) relative to the sphere's
    v_n = float(v @ n)
    v_t = v - v_n * n
    f = f_hertz * (1.0 + 1.5 * damping * v_n)
    if not f > 0.0:  # OpenSim 4.6: no normal and no friction force (module docstring)
        return np.zeros(3), P
    F = f * n
    slip = float(np.linalg.norm(v_t))
    if slip != 0.0:
        mu_s = _harmonic(plane_material.static_friction, sphere_material.static_friction)
        mu_d = _harmonic(plane_material.dynamic_friction, sphere_material.dynamic_friction)
        mu_v = _harmonic(plane_material.viscous_friction, sphere_material.viscous_friction)
        r = slip / transition_velocity
        mu = min(r, 1.0) * (mu_d + 2.0 * (mu_s - mu_d) / (1.0 + r * r)) + mu_v * slip
        F = F + f * mu * v_t / slip
    return F, P


def hunt_crossley_contact_forces(skeleton: OsimSkeleton, contacts: list[HuntCrossleyContact],
                                 q_i, v_i, *, only_applied: bool = True) -> ContactState:
    """Every pair's sphere kinematics, force, contact point and generalised forces at
    (q_i, v_i) in the independent coordinates (numpy; the same kinematics and tau = J_Pᵀ F as
    :func:`sphere_contact_forces`, the force of :func:`hunt_crossley_force`). Pairs whose force
    does not apply count zero in ``tau`` unless ``only_applied`` is False."""
    return _contact_state(skeleton, q_i, v_i, [
        (c.body, c.location, c.applies_force,
         lambda x, vx, w, c=c: hunt_crossley_force(x, vx, w, c.radius, c.plane,
                                                   c.plane_material, c.sphere_material,
                                                   c.transition_velocity))
        for c in contacts], only_applied)


def hunt_crossley_force_casadi(centre, velocity, omega, contact: HuntCrossleyContact
                               ) -> tuple[Any, Any]:
    """(F, P) of :func:`hunt_crossley_force` for one pair at casadi 3-vectors (the sphere's
    centre, its body point's velocity there and the body's angular velocity): the same law,
    its three switches (d > 0, f > 0, |v_t| > 0) as ``if_else``. The arguments of the powers
    and of |v_t| are guarded (d^(3/2) of d = R out of contact, |v_t| of 1 at zero slip,
    both masked by the switches) so that the
    expression and its derivatives stay finite on both sides of every switch; the law itself
    is not smooth there (module doc)."""
    import casadi as ca

    pm, sm = contact.plane_material, contact.sphere_material
    R = contact.radius
    n = ca.DM(np.asarray(contact.plane.normal, float))
    c = centre
    depth = R - ca.dot(c - ca.DM(np.asarray(contact.plane.point, float)), n)
    k1, k2 = pm.stiffness ** (2.0 / 3.0), sm.stiffness ** (2.0 / 3.0)
    s1 = k2 / (k1 + k2)
    k = k1 * s1
    damping = pm.dissipation * s1 + sm.dissipation * (1.0 - s1)
    touching = depth > 0
    d = ca.if_else(touching, depth, R)  # out of contact: any d > 0 (the force is masked)
    P_in = c - (R - 0.5 * d) * n + d * (0.5 - s1) * n
    P = ca.if_else(touching, P_in, c - R * n)
    f_hertz = (4.0 / 3.0) * k * d * ca.sqrt(R * k * d)
    v = -(velocity + ca.cross(omega, P_in - c))
    v_n = ca.dot(v, n)
    v_t = v - v_n * n
    f = f_hertz * (1.0 + 1.5 * damping * v_n)
    mu_s = _harmonic(pm.static_friction, sm.static_friction)
    mu_d = _harmonic(pm.dynamic_friction, sm.dynamic_friction)
    mu_v = _harmonic(pm.viscous_friction, sm.viscous_friction)
    slip2 = ca.dot(v_t, v_t)
    slipping = slip2 > 0
    slip = ca.sqrt(ca.if_else(slipping, slip2, 1.0))
    r = slip / contact.transition_velocity
    mu = ca.fmin(r, 1.0) * (mu_d + 2.0 * (mu_s - mu_d) / (1.0 + r * r)) + mu_v * slip
    friction = ca.if_else(slipping, f * mu / slip, 0.0) * v_t
    pushing = ca.logic_and(touching, f > 0)
    return ca.if_else(pushing, f * n + friction, ca.DM.zeros(3, 1)), P


def hunt_crossley_contact_forces_casadi(skeleton: OsimSkeleton,
                                        contacts: list[HuntCrossleyContact], q_i, v_i, *,
                                        only_applied: bool = True) -> tuple[Any, Any, Any]:
    """(forces, points, tau) at casadi (q_i, v_i): the n × 3 forces on the spheres and their
    points (world), and the nv × 1 generalised forces Σ J_Pᵀ F of the pairs whose force
    applies (all of them if ``only_applied`` is False); :func:`hunt_crossley_contact_forces`
    with :func:`hunt_crossley_force_casadi`."""
    import casadi as ca

    cm = skeleton.coupled()
    tau = ca.DM.zeros(cm.nv, 1)
    forces, points = [], []
    for contact in contacts:
        frame = skeleton.body_frames.get(contact.body)
        if frame is None:
            raise ValueError(f"contact: body '{contact.body}' is not a moving body of the "
                             f"skeleton {skeleton.source}")
        c, J, Jw = _casadi_body_point(cm, frame, contact.location, q_i)
        F, P = hunt_crossley_force_casadi(c, J @ v_i, Jw @ v_i, contact)
        forces.append(F.T)
        points.append(P.T)
        if only_applied and not contact.applies_force:
            continue
        tau = tau + J.T @ F + Jw.T @ ca.cross(P - c, F)
    empty = ca.DM.zeros(0, 3)
    return (ca.vertcat(*forces) if forces else empty, ca.vertcat(*points) if points else empty,
            tau)


def _geometry(r: _Reader, owner, name: str):
    """A contact geometry a HuntCrossleyForce names: in the ContactGeometrySet, or by path."""
    el = r.paths.get(f"/contactgeometryset/{name}")
    if el is None:
        el = r.paths.get(name if name.startswith("/") else f"/{name}")
    if el is None:
        raise r.error(owner, f"contact geometry '{name}' is not in the ContactGeometrySet",
                      valid="the name of a ContactHalfSpace or ContactSphere of the model")
    return el


def read_osim_hunt_crossley(path: str | Path) -> list[HuntCrossleyContact]:
    """Every HuntCrossleyForce of the OpenSim 4 file ``path`` (file order) as its
    half-space/sphere pairs (file order of the ContactParameters' geometry names): the
    geometry each ContactParameters lists gets that entry's material; every ContactHalfSpace
    (fixed to ground) meets every ContactSphere (on a moving body) of the same force. Other
    geometry classes raise ModelFileError; contacts between two spheres of one force (which
    Simbody would also compute for spheres on different bodies) are not modelled."""
    r = _Reader(Path(path))
    out: list[HuntCrossleyContact] = []
    seen: set[int] = set()
    for el in r.paths.values():
        if el.tag != "HuntCrossleyForce" or id(el) in seen:
            continue
        seen.add(id(el))
        name = el.get("name") or "HuntCrossleyForce"
        materials: dict[str, tuple[Any, HuntCrossleySurface]] = {}
        for pset in el:
            if not isinstance(pset.tag, str) or not pset.tag.endswith("ContactParametersSet"):
                continue
            for params in pset.iter():
                if not (isinstance(params.tag, str)
                        and params.tag.endswith("ContactParameters")):
                    continue
                values = {k: r.num(params, k, d, rule="nonneg")
                          for k, d in HUNT_CROSSLEY_PARAMETERS.items()}
                if not values["stiffness"] > 0.0:
                    raise r.error(params, f"HuntCrossleyForce '{name}': stiffness "
                                  f"{values['stiffness']:g}", valid="a stiffness > 0")
                for geo in (_text_of(params, "geometry") or "").split():
                    materials[geo] = (params, HuntCrossleySurface(**values))
        planes, spheres = [], []
        for geo, (params, material) in materials.items():
            g = _geometry(r, params, geo)
            body, X_BF = _frame_in(r, g)
            X = X_BF * pin.SE3(_euler_xyz(r.vec(g, "orientation", 3, (0.0, 0.0, 0.0))),
                               r.vec(g, "location", 3, (0.0, 0.0, 0.0)))
            if g.tag == "ContactHalfSpace":
                if body != "ground":
                    raise r.error(g, f"ContactHalfSpace '{geo}' is fixed to body '{body}'",
                                  valid="a half space fixed to ground")
                plane = GroundPlane(point=tuple(X.translation),
                                    normal=tuple(-X.rotation[:, 0]))
                planes.append((geo, plane, material))
            elif g.tag == "ContactSphere":
                if body == "ground":
                    raise r.error(g, f"ContactSphere '{geo}' is fixed to ground",
                                  valid="a sphere on a moving body")
                spheres.append((geo, body, tuple(float(x) for x in X.translation),
                                r.num(g, "radius", rule="pos"), material))
            else:
                raise r.unsupported(g, f"in HuntCrossleyForce '{name}'",
                                    "ContactHalfSpace, ContactSphere")
        v_tr = r.num(el, "transition_velocity", HUNT_CROSSLEY_TRANSITION_VELOCITY, rule="pos")
        applies = r.flag(el, "appliesForce", True)
        for hname, plane, hmat in planes:
            for sname, body, centre, radius, smat in spheres:
                out.append(HuntCrossleyContact(name, sname, body, centre, radius, hname, plane,
                                               hmat, smat, v_tr, applies))
    return out


__all__ = ["FORCE_PARAMETERS", "HUNT_CROSSLEY_PARAMETERS", "ContactState",
           "HuntCrossleyContact", "HuntCrossleySurface", "SphereContact",
           "body_point_kinematics", "hunt_crossley_contact_forces",
           "hunt_crossley_contact_forces_casadi", "hunt_crossley_force",
           "hunt_crossley_force_casadi",
           "read_osim_contacts", "read_osim_hunt_crossley", "sphere_contact_forces",
           "sphere_contact_forces_casadi"]
