"""Contact spheres on a ground plane: the smooth compliant law of OpenSim's
``SmoothSphereHalfSpaceForce``.

The law is Serrancolí, Falisse, Dembia, Vantilt, Tanghe, Lefeber, Jonkers, De Schutter & De
Groote (2019), "Subject-exoskeleton contact model calibration leads to accurate interaction
force predictions", IEEE Trans Neural Syst Rehabil Eng 27:2389: a Hunt-Crossley normal force
and a Stribeck/Coulomb/viscous friction force (the forms of Simbody's ``HuntCrossleyForce``;
Sherman, Seth & Delp 2011, Procedia IUTAM 2:241) with their switches replaced by smooth
functions, so that gradient-based optimal control can use it. It is the law OpenSim 4.6
evaluates in ``SimTK::SmoothSphereHalfSpaceForceImpl::calcForce`` (Simbody); the implementation
here is ours, written from that description and checked against OpenSim 4.6 itself
(tests/test_contact_sphere.py: force and moments within 4.4e-14 relative wherever the force
exceeds 1 mN; below, in the tanh switches' tails, within ~1e-17 of the switched force).

Geometry
--------
A sphere of radius R, its centre at c in the world, moving at v (the centre's velocity) and
spinning at omega (the angular velocity of the frame it is fixed in). The ground is the
half-space below the plane through p0 with outward unit normal n (into the free space; the
default is musclesim's world, +z up, the plane z = 0). Then

    indentation        delta = R - (c - p0) . n             (> 0: the sphere is in the ground)
    contact point      P = c - (R - delta/2) n               (halfway between the sphere's
                                                              lowest point and the surface)
    contact velocity   v_P = v + omega x (P - c)             (the sphere's material point at P)
    approach speed     delta_dot = -v_P . n                  (> 0: moving into the ground)
    slip velocity      v_t = v_P - (v_P . n) n.

Putting P halfway is Simbody's choice for two materials of equal stiffness (Sherman et al.
2011); it matters for the moment of the force and, when the sphere spins, for v_P.

Normal force
------------
With E the ``stiffness`` (plane-strain modulus, N/m^2) write k = E^(2/3) / 2: Simbody
combines two materials of stiffness k_i = E_i^(2/3) as k_1 k_2 / (k_1 + k_2), and the sphere
and the ground are taken to be of the same material; k sqrt(R k) = E sqrt(R) / 2^(3/2) is
then the constant of the Hertz force of a sphere on a flat, f = (4/3) k sqrt(R k)
delta^(3/2). The Hertz force, with |delta|^(3/2) made smooth at 0 by c_f
(``constant_contact_force``), and switched on by a tanh of steepness b_d
(``hertz_smoothing``, 1/m):

    f_H = (4/3) k sqrt(R k) (delta^2 + c_f)^(3/4) * (1 + tanh(b_d delta)) / 2.

Hunt-Crossley dissipation with coefficient c (``dissipation``, s/m), its factor switched off
by a tanh of steepness b_v (``hunt_crossley_smoothing``, s/m) where it would turn negative
(delta_dot < -2/(3c), a fast separation; with c = 0 the switch is 1):

    f_n = f_H (1 + (3/2) c delta_dot) * (1 + tanh(b_v (delta_dot + 2/(3c)))) / 2.

Out of contact f_n is not exactly zero: with delta = -2 cm and OpenSim's b_d = 300 the tanh
switch leaves 6e-6 of the Hertz value at |delta|^(3/2) (about 1 mN for R = 3 cm and E = 1e6
N/m^2); and at delta = 0 the force is the Hertz gain times c_f^(3/4)/2, not 0 (7 N for those
constants and OpenSim's c_f = 1e-5). Because (delta^2 + c_f)^(3/4) is even in delta, f_n rises
with delta everywhere only when c_f b_d^2 is above about 0.4 (OpenSim's defaults: 0.9); with a
smaller c_f it has a small bump just outside contact, near delta = -1/b_d. Past delta_dot =
-2/(3c) (a fast separation) the Hunt-Crossley switch lets f_n go negative, a pull of at most
0.209 (c / b_v) times the Hertz force (min of y (1 + tanh y)/2 = -0.139 at y = -0.64; 0.8 % of
it for c = 2 s/m and b_v = 50 s/m).

Friction
--------
With v_s = sqrt(|v_t|^2 + c_f) (c_f again, now in m^2/s^2: the slip speed never vanishes,
so v_t / v_s is smooth) and r = v_s / v_tr (v_tr the ``transition_velocity``, m/s), the
friction coefficient, static mu_s, dynamic mu_d, viscous mu_v (s/m):

    mu = min(r, 1) (mu_d + 2 (mu_s - mu_d) / (1 + r^2)) + mu_v v_s,

which rises from 0 to mu_s at r = 1 and falls towards mu_d at large slip (plus the viscous
part); its magnitude is mu f_n, its direction -v_t / v_s. The force on the sphere, applied at
P, in world coordinates:

    F = f_n n - mu f_n v_t / v_s.

The one kink (our change)
-------------------------
OpenSim's min(r, 1) has a kink at r = 1 (the slope of mu in r jumps by mu_s), so the
OpenSim law is only C0 in the slip velocity at |v_t| = sqrt(v_tr^2 - c_f). Here min(r, 1) is
replaced by the soft minimum of width w = ``stribeck_smoothing`` (dimensionless, in units of
r; *our choice*, not an OpenSim parameter):

    min_w(r, 1) = 1 - w log(1 + exp((1 - r) / w)) = min(r, 1) - w log(1 + exp(-|1 - r| / w)),

which lies below min(r, 1) by at most w log 2 (at r = 1) and by less than w exp(-|1 - r|/w)
elsewhere: with the default w = 0.01, less than 1.4e-13 once r is 25 % away from 1, so there
the force equals OpenSim's to round-off. The exponent is at most 1/w (r > 0), finite for
w >= 1/500. ``stribeck_smoothing = 0`` gives OpenSim's exact min (C0 at r = 1). With w > 0
the law is C-infinity in (c, v, omega) everywhere, in every array namespace: it has no kink
for :func:`musclesim.model.backend.smooth_casadi` to smooth, and gives the same value there.

Constants and their source
--------------------------
The names and defaults of the parameters are OpenSim 4.6's properties of
``SmoothSphereHalfSpaceForce`` (read from ``opensim.SmoothSphereHalfSpaceForce()`` in 4.6, and
in its source, ``OpenSim/Simulation/Model/SmoothSphereHalfSpaceForce.cpp``): stiffness 1 N/m^2,
dissipation 0 s/m, static, dynamic and viscous friction 0, transition_velocity 0.01 m/s,
constant_contact_force 1e-5, hertz_smoothing 300 /m, hunt_crossley_smoothing 50 s/m (the
stiffness and friction defaults are placeholders there as here: a model sets them). The
constants 4/3, 1/2, 2/3, 3/2 and 2 of the formulas are those of the Hertz, Hunt-Crossley and
Stribeck laws as Simbody writes them (Sherman et al. 2011). ``stribeck_smoothing`` = 0.01
is ours (above).

Array namespaces: ``xp`` is :data:`musclesim.model.backend.NP` (numpy; vectors of shape
(..., 3), so a batch of spheres or states is one call) or ``CA`` (casadi; 3-vectors as SX/MX
columns or lists of three scalars; results are 3x1 columns). The plane and the parameters are
numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.model.backend import NP

#: Default width of the soft min(r, 1) of the Stribeck curve, in units of r = v_s / v_tr
#: (*ours*; module docstring).
STRIBECK_SMOOTHING = 0.01
#: Smallest positive ``stribeck_smoothing``: exp(1/w) stays finite in double precision.
_MIN_STRIBECK_SMOOTHING = 1.0 / 500.0


def _vector3(value: Any, what: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} = {value!r} must be three finite numbers")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class GroundPlane:
    """The plane bounding the ground half-space: a ``point`` on it and its outward unit
    ``normal`` (from the ground into the free space). The default is musclesim's world,
    +z up (gravity along -z): the plane z = 0. A normal that is not of unit length is
    normalised."""

    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _vector3(self.point, "GroundPlane.point"))
        n = np.array(_vector3(self.normal, "GroundPlane.normal"))
        norm = float(np.linalg.norm(n))
        if not norm > 0.0:
            raise ValueError(f"GroundPlane.normal = {self.normal} must not be zero")
        object.__setattr__(self, "normal", _vector3(n / norm, "GroundPlane.normal"))


GROUND = GroundPlane()
"""The plane z = 0, +z up."""


def _tanh(x: Any, xp: Any) -> Any:
    fn = getattr(xp, "tanh", None)
    if fn is not None:
        return fn(x)
    if xp.name == "numpy":
        return np.tanh(x)
    import casadi as ca

    return ca.tanh(x)


def _components(x: Any, xp: Any) -> list[Any]:
    if xp.name == "numpy":
        arr = np.asarray(x, dtype=float)
        if arr.shape[-1:] != (3,):
            raise ValueError(f"contact sphere: expected vectors of shape (..., 3), got "
                             f"{arr.shape}")
        return [arr[..., i] for i in range(3)]
    return [x[i] for i in range(3)]


def _stack(parts: list[Any], xp: Any) -> Any:
    if xp.name == "numpy":
        return np.stack(np.broadcast_arrays(*parts), axis=-1)
    import casadi as ca

    return ca.vertcat(*parts)


@dataclass(frozen=True)
class ContactSphere:
    """A contact sphere fixed in a frame, with OpenSim's ``SmoothSphereHalfSpaceForce`` law
    against a ground plane (module docstring for the equations and the constants' sources).

    Attributes
    ----------
    name : the sphere's name
    frame : name of the frame (body or link) the sphere is fixed in
    location : the sphere's centre in that frame [m] (OpenSim ``ContactSphere.location``)
    radius : R [m], > 0
    stiffness : E [N/m^2], > 0 (OpenSim default 1)
    dissipation : c [s/m], >= 0 (default 0)
    static_friction : mu_s, >= 0 (default 0)
    dynamic_friction : mu_d, >= 0 (default 0)
    viscous_friction : mu_v [s/m], >= 0 (default 0)
    transition_velocity : v_tr [m/s], > 0 (default 0.01)
    constant_contact_force : c_f, > 0 (default 1e-5; added to delta^2 in m^2 and to |v_t|^2
        in m^2/s^2, not a force despite OpenSim's name)
    hertz_smoothing : b_d [1/m], > 0 (default 300)
    hunt_crossley_smoothing : b_v [s/m], > 0 (default 50)
    stribeck_smoothing : w, the width of the soft min(r, 1) in units of r (*ours*, default
        0.01; 0 for OpenSim's exact, C0, min; otherwise >= 1/500)
    """

    name: str
    frame: str
    location: tuple[float, float, float]
    radius: float
    stiffness: float = 1.0
    dissipation: float = 0.0
    static_friction: float = 0.0
    dynamic_friction: float = 0.0
    viscous_friction: float = 0.0
    transition_velocity: float = 0.01
    constant_contact_force: float = 1e-5
    hertz_smoothing: float = 300.0
    hunt_crossley_smoothing: float = 50.0
    stribeck_smoothing: float = field(default=STRIBECK_SMOOTHING)

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"ContactSphere: name = {self.name!r} must be a non-empty string")
        if not (isinstance(self.frame, str) and self.frame):
            raise ValueError(f"ContactSphere {self.name}: frame = {self.frame!r} must be a "
                             "non-empty string")
        object.__setattr__(self, "location",
                           _vector3(self.location, f"ContactSphere {self.name}: location"))
        checks = (("radius", True), ("stiffness", True), ("dissipation", False),
                  ("static_friction", False), ("dynamic_friction", False),
                  ("viscous_friction", False), ("transition_velocity", True),
                  ("constant_contact_force", True), ("hertz_smoothing", True),
                  ("hunt_crossley_smoothing", True), ("stribeck_smoothing", False))
        for attr, positive in checks:
            value = float(getattr(self, attr))
            ok = math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
            if not ok:
                raise ValueError(f"ContactSphere {self.name}: {attr} = {value} must be "
                                 f"{'positive' if positive else 'non-negative'}")
            object.__setattr__(self, attr, value)
        if 0.0 < self.stribeck_smoothing < _MIN_STRIBECK_SMOOTHING:
            raise ValueError(f"ContactSphere {self.name}: stribeck_smoothing = "
                             f"{self.stribeck_smoothing} must be 0 or >= "
                             f"{_MIN_STRIBECK_SMOOTHING}")

    def _stribeck_min(self, r: Any, xp: Any) -> Any:
        """min(r, 1), soft of width ``stribeck_smoothing`` (exact for 0), for r > 0."""
        w = self.stribeck_smoothing
        if w == 0.0:
            return xp.minimum(r, 1.0)
        return 1.0 - w * xp.log(1.0 + xp.exp((1.0 - r) / w))

    def force(self, centre: Any, velocity: Any, omega: Any = None, *,
              plane: GroundPlane = GROUND, xp: Any = NP) -> tuple[Any, Any]:
        """The contact force on the sphere and its point of application (module docstring).

        Parameters
        ----------
        centre : the sphere centre's world position c [m], (..., 3) or a casadi 3-vector
        velocity : the centre's world velocity v [m/s], same shape
        omega : the world angular velocity of the sphere's frame [rad/s] (None: 0); the slip
            is that of the sphere's material point at the contact point, as in OpenSim
        plane : the ground plane (default z = 0, +z up)
        xp : array namespace (:mod:`musclesim.model.backend`)

        Returns
        -------
        (F, P): the force on the sphere [N] and the contact point [m], world coordinates,
        shape (..., 3) for numpy, 3x1 for casadi. The ground gets -F at P.
        """
        c = _components(centre, xp)
        v = _components(velocity, xp)
        n = plane.normal
        p0 = plane.point
        R = self.radius

        # Geometry: indentation, contact point, velocity of the sphere's point there.
        height = sum((c[i] - p0[i]) * n[i] for i in range(3))
        delta = R - height
        arm = delta * 0.5 - R  # P - c = arm * n
        point = [c[i] + arm * n[i] for i in range(3)]
        if omega is None:
            vp = v
        else:
            w = _components(omega, xp)
            r_pc = [arm * n[i] for i in range(3)]
            vp = [v[0] + w[1] * r_pc[2] - w[2] * r_pc[1],
                  v[1] + w[2] * r_pc[0] - w[0] * r_pc[2],
                  v[2] + w[0] * r_pc[1] - w[1] * r_pc[0]]
        vn = sum(vp[i] * n[i] for i in range(3))  # = -delta_dot
        delta_dot = -vn
        vt = [vp[i] - vn * n[i] for i in range(3)]

        # Normal force: smooth Hertz, then Hunt-Crossley.
        cf = self.constant_contact_force
        k = 0.5 * self.stiffness ** (2.0 / 3.0)
        hertz_gain = (4.0 / 3.0) * k * math.sqrt(R * k)
        f_hertz = hertz_gain * xp.sqrt(delta * delta + cf) ** 1.5
        f_hertz = f_hertz * (0.5 + 0.5 * _tanh(self.hertz_smoothing * delta, xp))
        c_hc = self.dissipation
        f_n = f_hertz * (1.0 + 1.5 * c_hc * delta_dot)
        if c_hc > 0.0:  # a parameter, not a state value: with c = 0 the switch is 1
            switch_at = 2.0 / (3.0 * c_hc)
            f_n = f_n * (0.5 + 0.5 * _tanh(self.hunt_crossley_smoothing
                                           * (delta_dot + switch_at), xp))

        # Friction: smooth Stribeck + Coulomb + viscous, against the slip.
        v_slip = xp.sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2] + cf)
        r = v_slip / self.transition_velocity
        mu_s, mu_d = self.static_friction, self.dynamic_friction
        mu = (self._stribeck_min(r, xp) * (mu_d + 2.0 * (mu_s - mu_d) / (1.0 + r * r))
              + self.viscous_friction * v_slip)
        f_t = f_n * mu / v_slip
        force = [f_n * n[i] - f_t * vt[i] for i in range(3)]
        return _stack(force, xp), _stack(point, xp)

    def indentation(self, centre: Any, *, plane: GroundPlane = GROUND, xp: Any = NP) -> Any:
        """delta = R - (c - p0) . n [m], > 0 when the sphere is in the ground."""
        c = _components(centre, xp)
        return self.radius - sum((c[i] - plane.point[i]) * plane.normal[i] for i in range(3))
