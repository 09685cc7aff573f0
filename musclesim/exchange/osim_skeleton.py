"""The skeleton of any OpenSim 4 model file: its body/joint tree as a ``pin.Model`` plus the
couplings between its coordinates, read with lxml (no ``opensim`` import here).

:func:`read_osim_skeleton` returns an :class:`OsimSkeleton`; ``skeleton.coupled()`` is the
:class:`~musclesim.multibody.CoupledMultibody` of the model in its independent coordinates
(every coordinate that is neither locked nor the dependent one of a
``CoordinateCouplerConstraint``) and ``skeleton.tree()`` the same tree in OpenSim's mobilities
(every coordinate independent: the space of Simbody's ``calcM``).

What is read:

* ``Body``: ``mass``, ``mass_center`` and ``inertia`` (Ixx Iyy Izz Ixy Ixz Iyz about the mass
  centre, in the body frame); ``Ground``; ``gravity``.
* ``PhysicalOffsetFrame`` s (anywhere, chained): ``translation`` in the parent frame and
  ``orientation`` as X-Y-Z body-fixed Euler angles, R = Rx(a) Ry(b) Rz(c); they become the
  placements of the pin joints and bodies.
* Joints, each connecting its parent frame F (on the parent body) to its child frame M (on the
  child body) by a motion X_FM(q):

  - ``CustomJoint``: its ``SpatialTransform`` of three rotations and three translations
    (``TransformAxis``: ``axis``, ``coordinates``, ``function``). As Simbody's FunctionBased
    mobilizer builds it, X_FM = (R, p) with R = R(s1, a1) R(s2, a2) R(s3, a3) (body-fixed: each
    rotation about its axis after the previous rotations) and p = s4 a4 + s5 a5 + s6 a6 (in
    F), every s_k a function of the joint's coordinates and every axis normalised. Here it is a
    chain of one-degree-of-freedom pin joints: a prismatic joint along each moving translation
    axis (in F), then a revolute joint about each moving rotation axis, in OpenSim's order;
    constant axes become fixed placements. An axis whose function is the identity
    (``LinearFunction`` 1, 0) of a coordinate carries that coordinate; any other function
    (``LinearFunction``, ``SimmSpline``, ``PolynomialFunction``, ``Constant``, a
    ``MultiplierFunction`` of one of these) makes the axis a :class:`Coupling` on the
    coordinate. A coordinate that no axis carries as the identity (the patella's angle in
    leg6dof9musc, a spline of which turns the patella) gets a massless leaf joint of its own,
    the independent side of its axes' couplings.
  - ``PinJoint`` (rotation about z of F), ``SliderJoint`` (translation along x),
    ``PlanarJoint`` (rotation about z, translations along x and y of F), ``BallJoint`` (X-Y-Z
    body-fixed Euler angles) and ``FreeJoint`` (the same, then translations in F): the same
    chains. OpenSim runs Ball and Free with Euler angles, but its *speeds* for them are the
    angular velocity of M in F (expressed in F), not the angles' rates, which are this
    model's velocities: :meth:`OsimSkeleton.opensim_speed_matrix` converts.
  - ``WeldJoint``: no pin joint; the child body's inertia is added to the parent's joint.

* ``Coordinate``: ``default_value``, ``range``, ``clamped``, ``locked``. A locked coordinate is
  held at its default value (a :class:`Coupling` to a :class:`Constant`; its axes' couplings
  become constants), as OpenSim's lock constraint holds it in the default state.
* ``CoordinateCouplerConstraint`` (enforced): dependent = scale_factor · f(independent), a
  :class:`Coupling`; couplings on a coordinate that is itself coupled are composed onto the
  independent one (:class:`Composed`).

Two CustomJoint patterns are noted as evaluated differently by OpenSim 4.6 itself (measured
in tests/test_osim_skeleton.py, neither in the published models): a constant rotation of no
coordinate before a moving one (OpenSim's velocities and mass matrix take it as zero, its
positions do not), and some rotations driven by one coordinate (one coordinate moving all
three, say: OpenSim's velocity-product terms are not the derivative of its velocities). This
module follows the joint's X_FM(q), which OpenSim's positions match.

Ignored with a note in :attr:`OsimSkeleton.notes`: display geometry, wrap objects, forces
(muscles included), markers, controllers, probes, contact geometry, clamping (it limits
``setValue``, not the dynamics). Anything else in the skeleton's part of the file (other joint
and constraint classes, other functions, a reversed joint, a prescribed coordinate, a closed
loop) raises :class:`~musclesim.errors.ModelFileError` naming the element, its line and what
is supported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import ModelFileError, UsageError
from ..multibody.coupling import Constant, CoupledMultibody, Coupling, LinearFunction, SimmSpline
from .osim_xml import OsimReader, _elements, _objects, _text

JOINT_TYPES = ("CustomJoint", "PinJoint", "SliderJoint", "PlanarJoint", "BallJoint", "FreeJoint",
               "WeldJoint")
"""The joint classes read."""
FUNCTION_TYPES = ("Constant", "LinearFunction", "SimmSpline", "PolynomialFunction",
                  "MultiplierFunction")
"""The function classes read (in TransformAxes and coordinate couplers)."""
CONSTRAINT_TYPES = ("CoordinateCouplerConstraint",)
"""The constraint classes read."""

SET_NAMES = {"BodySet": "bodyset", "JointSet": "jointset", "ForceSet": "forceset",
             "MarkerSet": "markerset", "ControllerSet": "controllerset",
             "ConstraintSet": "constraintset", "ContactGeometrySet": "contactgeometryset",
             "ProbeSet": "probeset", "ComponentSet": "componentset", "Ground": "ground"}
IGNORED_SETS = {"ForceSet": "force", "MarkerSet": "marker", "ControllerSet": "controller",
                "ContactGeometrySet": "contact geometry", "ProbeSet": "probe",
                "ComponentSet": "extra component"}
#: the plurals of IGNORED_SETS' words that are not the word + "s"
_PLURALS = {"contact geometry": "contact geometries"}
MODEL_PROPERTIES = {"credits", "publications", "length_units", "force_units", "gravity",
                    "assembly_accuracy", "ModelVisualPreferences", "defaults", "FrameGeometry",
                    "attached_geometry", "WrapObjectSet", "Ground", "BodySet", "JointSet",
                    "ConstraintSet", "components", *IGNORED_SETS}
SKELETAL = set(JOINT_TYPES) | {"Body", "Joint"} | set(CONSTRAINT_TYPES)
FRAME_PARTS = {"socket_parent", "translation", "orientation", "FrameGeometry",
               "attached_geometry", "components", "WrapObjectSet"}
BODY_PARTS = {"mass", "mass_center", "inertia", "FrameGeometry", "attached_geometry",
              "components", "WrapObjectSet"}
JOINT_PARTS = {"socket_parent_frame", "socket_child_frame", "coordinates", "frames",
               "components", "reverse", "SpatialTransform"}
COORDINATE_PARTS = {"default_value", "default_speed_value", "range", "clamped", "locked",
                    "prescribed_function", "prescribed", "is_free_to_satisfy_constraints",
                    "motion_type", "components"}
AXIS_NAMES = ("rotation1", "rotation2", "rotation3", "translation1", "translation2",
              "translation3")

#: the fixed SpatialTransforms of the other joint types: (axis name, kind, axis, coordinate #)
_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
FIXED_TRANSFORMS: dict[str, list[tuple[str, str, tuple[float, ...], int]]] = {
    "PinJoint": [("rotation1", "rot", _Z, 0)],
    "SliderJoint": [("translation1", "trans", _X, 0)],
    "PlanarJoint": [("rotation1", "rot", _Z, 0), ("translation1", "trans", _X, 1),
                    ("translation2", "trans", _Y, 2)],
    "BallJoint": [("rotation1", "rot", _X, 0), ("rotation2", "rot", _Y, 1),
                  ("rotation3", "rot", _Z, 2)],
    "FreeJoint": [("rotation1", "rot", _X, 0), ("rotation2", "rot", _Y, 1),
                  ("rotation3", "rot", _Z, 2), ("translation1", "trans", _X, 3),
                  ("translation2", "trans", _Y, 4), ("translation3", "trans", _Z, 5)],
    "WeldJoint": [],
}


# --- functions beyond musclesim.multibody.coupling's ----------------------------------------------


@dataclass(frozen=True)
class Polynomial:
    """OpenSim's ``PolynomialFunction``: f(x) = c0 x^n + c1 x^(n-1) + ... + cn (coefficients from
    the highest order down, as OpenSim writes them)."""

    coefficients: tuple[float, ...]

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        c = [float(v) for v in self.coefficients]
        n = len(c) - 1
        d1 = [c[k] * (n - k) for k in range(n)]
        d2 = [d1[k] * (n - 1 - k) for k in range(n - 1)]

        def horner(coef):
            if not coef:
                return 0.0 * x
            out = coef[0] + 0.0 * x
            for a in coef[1:]:
                out = out * x + a
            return out
        return horner(c), horner(d1), horner(d2)

    def __call__(self, x):
        return self.evaluate(x)[0]


@dataclass(frozen=True)
class Scaled:
    """scale · function(x) (OpenSim's ``MultiplierFunction``; a coupler's scale_factor)."""

    scale: float
    function: Any

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        f, d1, d2 = self.function.evaluate(x)
        k = float(self.scale)
        return k * f, k * d1, k * d2

    def __call__(self, x):
        return self.evaluate(x)[0]


@dataclass(frozen=True)
class Composed:
    """outer(inner(x)), with the chain rule: f' = outer'(g) g', f'' = outer''(g) g'² +
    outer'(g) g'' (a TransformAxis function of a coordinate that a coupler makes a function of
    another)."""

    outer: Any
    inner: Any

    def evaluate(self, x) -> tuple[Any, Any, Any]:
        g, g1, g2 = self.inner.evaluate(x)
        f, f1, f2 = self.outer.evaluate(g)
        return f, f1 * g1, f2 * g1 * g1 + f1 * g2

    def __call__(self, x):
        return self.evaluate(x)[0]


def _value(function, x: float) -> float:
    return float(function.evaluate(float(x))[0])


def scaled(k: float, function):
    """k · function, simplified where the class allows."""
    if k == 1.0:
        return function
    if isinstance(function, LinearFunction):
        return LinearFunction(k * function.slope, k * function.intercept)
    if isinstance(function, Constant):
        return Constant(k * function.value)
    if isinstance(function, Scaled):
        return scaled(k * function.scale, function.function)
    return Scaled(k, function)


def composed(outer, inner):
    """outer ∘ inner (``None`` is the identity), simplified where the classes allow."""
    if inner is None:
        return outer
    if outer is None:
        return inner
    if isinstance(outer, Constant):
        return outer
    if isinstance(inner, Constant):
        return Constant(_value(outer, inner.value))
    if isinstance(outer, LinearFunction) and isinstance(inner, LinearFunction):
        return LinearFunction(outer.slope * inner.slope,
                              outer.slope * inner.intercept + outer.intercept)
    return Composed(outer, inner)


def is_identity(function) -> bool:
    return (isinstance(function, LinearFunction) and function.slope == 1.0
            and function.intercept == 0.0)


# --- results --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OsimCoordinate:
    """One coordinate of the model, as the file defines it."""

    name: str
    joint: str  # the OpenSim joint that owns it
    joint_type: str  # its class
    kind: str  # "rotational" or "translational" (of the first axis it moves)
    default: float
    range: tuple[float, float]
    locked: bool
    clamped: bool
    pin_joint: str  # the pin joint whose q is the coordinate's value
    line: int | None


@dataclass
class OsimSkeleton:
    """The body/joint tree of an OpenSim model (module doc).

    ``model`` has one 1-DoF pin joint per moving axis (and one massless leaf joint per
    coordinate no axis carries as the identity), a BODY frame per OpenSim body (its name;
    ground is the universe), gravity from the file. ``couplings`` make the model's dependent
    joints functions of the independent coordinates (every axis not carried as a coordinate,
    locked coordinates, coupler constraints); ``joint_couplings`` only the axes' functions of
    their own joint's coordinates (OpenSim's mobilities, every coordinate independent)."""

    source: str
    model: pin.Model
    couplings: list[Coupling]
    joint_couplings: list[Coupling]
    #: the independent coordinates, in the q_i order of :meth:`coupled`
    coordinate_names: list[str]
    #: every coordinate (OpenSim's mobilities), in the q order of :meth:`tree`
    mobility_names: list[str]
    #: locked coordinates and the value they are held at
    locked: dict[str, float]
    #: OpenSim coordinate -> the pin joint whose q is its value
    joint_of_coordinate: dict[str, str]
    coordinates: dict[str, OsimCoordinate]
    #: dependent coordinate -> (independent coordinate, function) of each coupler constraint
    coupled_coordinates: dict[str, tuple[str, Any]]
    #: OpenSim body -> its pin frame (same name)
    body_frames: dict[str, str]
    #: (x, y, z) rotation coordinates of each BallJoint and FreeJoint, whose OpenSim speeds are
    #: angular velocities (see :meth:`opensim_speed_matrix`)
    angular_velocity_coordinates: list[tuple[str, str, str]]
    gravity: np.ndarray
    notes: list[str] = field(default_factory=list)
    _cache: dict[str, CoupledMultibody] = field(default_factory=dict, repr=False)

    def coupled(self) -> CoupledMultibody:
        """The dynamics in the independent coordinates (:attr:`coordinate_names`)."""
        if "coupled" not in self._cache:
            self._cache["coupled"] = CoupledMultibody(self.model, self.couplings, self.source)
        return self._cache["coupled"]

    def tree(self) -> CoupledMultibody:
        """The dynamics in OpenSim's mobilities (:attr:`mobility_names`): locks and coupler
        constraints left out."""
        if "tree" not in self._cache:
            self._cache["tree"] = CoupledMultibody(self.model, self.joint_couplings,
                                                   self.source)
        return self._cache["tree"]

    def mobility_index(self) -> list[int]:
        """The full-q index of every coordinate's joint, in :attr:`mobility_names` order."""
        model = self.model
        return [int(model.joints[model.getJointId(self.joint_of_coordinate[c])].idx_q)
                for c in self.mobility_names]

    def mobility_state(self, q_i, v_i=None) -> tuple[np.ndarray, np.ndarray | None]:
        """(q, v) of :meth:`tree` (every coordinate's value and velocity) at the independent
        (q_i, v_i) of :meth:`coupled` (numpy)."""
        cm = self.coupled()
        idx = self.mobility_index()
        q = np.asarray(cm.configuration(np.asarray(q_i, float)), float)[idx]
        if v_i is None:
            return q, None
        v = np.asarray(cm.velocity(np.asarray(q_i, float), np.asarray(v_i, float)), float)
        return q, v[idx]

    def mobility_acceleration(self, q_i, v_i, a_i) -> np.ndarray:
        """Every coordinate's acceleration (the :meth:`tree` a) at (q_i, v_i, a_i)."""
        a = self.coupled().acceleration(np.asarray(q_i, float), np.asarray(v_i, float),
                                        np.asarray(a_i, float))
        return np.asarray(a, float)[self.mobility_index()]

    def coordinate_values(self, q_i) -> dict[str, float]:
        """Every coordinate's value at the independent coordinates q_i."""
        q, _ = self.mobility_state(q_i)
        return dict(zip(self.mobility_names, (float(x) for x in q), strict=True))

    def opensim_speed_matrix(self, q: Sequence[float]) -> np.ndarray:
        """T(q) with OpenSim's speeds u = T(q) v, q and v those of :meth:`tree` (in
        :attr:`mobility_names` order; u in the same order, not in Simbody's). The identity but
        for the rotations of Ball and Free joints, whose OpenSim speeds are the angular
        velocity ω = W(θ) θ̇ of M in F (in F), W = [e_x, Rx(θ1) e_y, Rx(θ1) Ry(θ2) e_z]."""
        q = np.asarray(q, float)
        T = np.eye(len(self.mobility_names))
        for idx in self._triples():
            T[np.ix_(idx, idx)] = _euler_w(q[idx])
        return T

    def opensim_speed_bias(self, q: Sequence[float], v: Sequence[float]) -> np.ndarray:
        """Ṫ(q, v) v: OpenSim's u̇ = T v̇ + Ṫ v (zero but for Ball and Free rotations)."""
        q, v = np.asarray(q, float), np.asarray(v, float)
        out = np.zeros(len(self.mobility_names))
        for idx in self._triples():
            W = _euler_w(q[idx])
            rate = v[idx]
            w1 = W[:, 0] * rate[0]
            w2 = w1 + W[:, 1] * rate[1]
            out[idx] = np.cross(w1, W[:, 1]) * rate[1] + np.cross(w2, W[:, 2]) * rate[2]
        return out

    def _triples(self) -> list[list[int]]:
        pos = {c: k for k, c in enumerate(self.mobility_names)}
        return [[pos[c] for c in triple] for triple in self.angular_velocity_coordinates]


def _euler_w(angles: np.ndarray) -> np.ndarray:
    a, b = float(angles[0]), float(angles[1])
    Rx = _rotation(np.array(_X), a)
    Rxy = Rx @ _rotation(np.array(_Y), b)
    return np.column_stack([np.array(_X), Rx @ np.array(_Y), Rxy @ np.array(_Z)])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues, as Simbody's)."""
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return c * np.eye(3) + (1.0 - c) * np.outer(axis, axis) + s * K


def _euler_xyz(angles: np.ndarray) -> np.ndarray:
    """OpenSim's ``orientation``: X-Y-Z body-fixed angles, R = Rx(a) Ry(b) Rz(c)."""
    a, b, c = (float(v) for v in angles)
    return _rotation(np.array(_X), a) @ _rotation(np.array(_Y), b) @ _rotation(np.array(_Z), c)


# --- reading --------------------------------------------------------------------------------------


@dataclass
class _Axis:
    name: str  # rotation1 ... translation3
    kind: str  # "rot" or "trans"
    axis: np.ndarray  # unit, in F
    coordinate: str | None
    function: Any  # of the coordinate; a Constant when coordinate is None
    el: Any


@dataclass
class _Inertia:
    """A rigid body's mass, first moment and rotational inertia about a joint frame's origin."""

    m: float = 0.0
    h: np.ndarray = field(default_factory=lambda: np.zeros(3))
    Ibar: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def add(self, mass: float, com: np.ndarray, Ic: np.ndarray, X: pin.SE3) -> None:
        """Add a body of (mass, com, Ic about the COM) in its frame, placed at X in this one."""
        R, p = X.rotation, X.translation
        c = R @ com + p
        self.m += mass
        self.h = self.h + mass * c
        self.Ibar = self.Ibar + R @ Ic @ R.T + mass * (c @ c * np.eye(3) - np.outer(c, c))

    def pin(self) -> pin.Inertia:
        if self.m > 0:
            c = self.h / self.m
            Ic = self.Ibar - self.m * (c @ c * np.eye(3) - np.outer(c, c))
            return pin.Inertia(self.m, c, 0.5 * (Ic + Ic.T))
        return pin.Inertia(0.0, np.zeros(3), 0.5 * (self.Ibar + self.Ibar.T))


class _Reader(OsimReader):
    """One .osim file (:class:`.osim_xml.OsimReader`) with the frames and functions the
    skeleton needs."""

    READER = "musclesim's OpenSim skeleton reader"

    def __init__(self, file: Path) -> None:
        super().__init__(file)
        if "/ground" not in self.paths:  # OpenSim makes a Ground when the file has none
            self.paths["/ground"] = etree.Element("Ground", name="ground")

    def check_parts(self, el, allowed: set[str], what: str) -> None:
        for c in _elements(el):
            if c.tag not in allowed:
                raise self.unsupported(c, f"inside {what}", ", ".join(sorted(allowed)))

    def frame_pose(self, el, seen: tuple = ()) -> tuple[str, pin.SE3]:
        """(body, X_BF): the body a physical frame is fixed to and its pose in the body."""
        if el.tag == "Ground":
            return "ground", pin.SE3.Identity()
        if el.tag == "Body":
            return el.get("name"), pin.SE3.Identity()
        if el.tag != "PhysicalOffsetFrame":
            raise self.unsupported(el, "as a joint's or frame's frame",
                                   "Ground, Body, PhysicalOffsetFrame")
        if el in seen:
            raise self.error(el, "PhysicalOffsetFrames form a cycle", valid="a tree of frames")
        self.check_parts(el, FRAME_PARTS, f"PhysicalOffsetFrame '{el.get('name')}'")
        parent = self.resolve(el, _text(el, "socket_parent"), "socket_parent")
        body, X0 = self.frame_pose(parent, (*seen, el))
        X = pin.SE3(_euler_xyz(self.vec(el, "orientation", 3, (0.0, 0.0, 0.0))),
                    self.vec(el, "translation", 3, (0.0, 0.0, 0.0)))
        return body, X0 * X

    # --- functions ----------------------------------------------------------------------------
    def function(self, el):
        """A coupling function from an OpenSim Function element."""
        tag = el.tag
        if tag == "Constant":
            return Constant(self.num(el, "value", 0.0))
        if tag == "LinearFunction":
            a, b = self.vec(el, "coefficients", 2, (1.0, 0.0))
            return LinearFunction(float(a), float(b))
        if tag == "SimmSpline":
            x, y = self.numbers(el, "x"), self.numbers(el, "y")
            try:
                return SimmSpline(x, y)
            except UsageError as exc:
                raise self.error(el, str(exc), valid="at least two knots, x increasing, as "
                                 "many y as x") from None
        if tag == "PolynomialFunction":
            c = self.numbers(el, "coefficients", None, (0.0,))
            return Polynomial(tuple(float(v) for v in c))
        if tag == "MultiplierFunction":
            inner = el.find("function")
            holders = [inner] if inner is not None else []
            kids = [c for h in holders for c in _elements(h)]
            if not kids:
                kids = [c for c in _elements(el) if c.tag in FUNCTION_TYPES or
                        c.tag.endswith("Function") or c.tag.endswith("Spline")]
            if len(kids) != 1:
                raise self.error(el, f"MultiplierFunction holds {len(kids)} functions",
                                 valid="exactly one, in <function>")
            return scaled(self.num(el, "scale", 1.0), self.function(kids[0]))
        raise self.unsupported(el, "(a function)", ", ".join(FUNCTION_TYPES))

    def function_child(self, el, what: str):
        """The one function element inside ``el`` (a TransformAxis or coupler property)."""
        kids = [c for c in _elements(el) if c.tag not in ("coordinates", "axis")]
        if not kids:
            return None
        if len(kids) == 1 and kids[0].tag == "function":  # <function><LinearFunction>...
            kids = _elements(kids[0])
        if len(kids) != 1:
            raise self.error(el, f"{what} holds {len(kids)} elements",
                             valid="one function: " + ", ".join(FUNCTION_TYPES))
        return self.function(kids[0])


def _simbody_caveats(jname: str, axes: list[_Axis], order: list[str]) -> list[str]:
    """Notes on two CustomJoint patterns that OpenSim 4.6 (its Simbody FunctionBased
    mobilizer) evaluates inconsistently, measured in tests/test_osim_skeleton.py: musclesim
    follows the joint's kinematics X_FM(q), as OpenSim's positions do.

    1. A constant rotation of no coordinate before a moving one: OpenSim's velocities and
       calcM take that rotation as zero (its positions do not).
    2. The velocity-product terms Ḣu take the angular velocity after the first rotation as
       that of the first mobility alone (and, with three or more mobilities, the one after the
       second rotation as that of all mobilities but the third): wrong when the first
       mobility also moves the third rotation, another one moves the first rotation, or the
       third mobility moves the first or second rotation (the second, or third, rotation
       moving)."""
    rot = axes[:3]
    moving = [a.coordinate is not None and not isinstance(a.function, Constant) for a in rot]
    out = []
    for k in (0, 1):
        a = rot[k]
        if a.coordinate is None and _value(a.function, 0.0) != 0.0 and any(moving[k + 1:]):
            out.append(f"CustomJoint '{jname}': its constant {a.name} (no coordinate) precedes a "
                       "moving rotation; OpenSim 4.6's velocities and mass matrix take it as "
                       "zero (its positions do not), so OpenSim's dynamics of this joint "
                       "differ from these")

    def drives(mob: int, r: int) -> bool:
        return mob < len(order) and moving[r] and rot[r].coordinate == order[mob]

    col1 = moving[1] and ((moving[0] and rot[0].coordinate != order[0]) or drives(0, 2))
    col2 = len(order) > 2 and moving[2] and (drives(2, 0) or drives(2, 1))
    if col1 or col2:
        out.append(f"CustomJoint '{jname}': its rotations are driven in a pattern whose "
                   "velocity-product terms OpenSim 4.6 evaluates wrongly (its accelerations "
                   "at non-zero speed differ from these; positions, velocities, mass matrix "
                   "and accelerations at rest agree)")
    return out


def _names(text: str | None) -> list[str]:
    return [] if not text else text.split()


def _pin_joint(kind: str, axis: np.ndarray):
    """A 1-DoF pin joint model about/along the unit ``axis``."""
    for k, letter in enumerate("XYZ"):
        e = np.zeros(3)
        e[k] = 1.0
        if np.array_equal(axis, e):
            return getattr(pin, f"JointModel{'R' if kind == 'rot' else 'P'}{letter}")()
    if kind == "rot":
        return pin.JointModelRevoluteUnaligned(axis)
    return pin.JointModelPrismaticUnaligned(axis)


class _Builder:
    """The pin.Model, joint by joint, and the couplings' raw material."""

    def __init__(self, reader: _Reader, name: str) -> None:
        self.r = reader
        self.model = pin.Model()
        self.model.name = name
        self.body_joint: dict[str, int] = {"ground": 0}
        self.body_in_joint: dict[str, pin.SE3] = {"ground": pin.SE3.Identity()}
        self.inertias: dict[int, _Inertia] = {}
        self.body_frames: list[tuple[str, int, pin.SE3]] = []
        self.coordinates: dict[str, OsimCoordinate] = {}
        self.axis_couplings: list[tuple[str, str, Any]] = []  # (pin joint, coordinate, f)
        self.angular: list[tuple[str, str, str]] = []
        self.notes: list[str] = []
        self.joint_names: set[str] = set()
        self.bodies: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}

    def add_joint(self, parent: int, jmodel, placement: pin.SE3, name: str, el) -> int:
        if name in self.joint_names:
            raise self.r.error(el, f"two pin joints would be named '{name}' (a coordinate "
                               "named like another joint's axis?)", valid="unique names")
        self.joint_names.add(name)
        return int(self.model.addJoint(parent, jmodel, placement, name))

    def place_body(self, name: str, body, jid: int, X_JB: pin.SE3) -> None:
        self.body_joint[name] = jid
        self.body_in_joint[name] = X_JB
        mass, com, Ic = body
        self.inertias.setdefault(jid, _Inertia()).add(mass, com, Ic, X_JB)
        self.body_frames.append((name, jid, X_JB))

    def coordinates_of(self, j, jname: str, jtype: str, needed: list[str] | None,
                       count: int | None) -> dict[str, Any]:
        """The joint's <Coordinate> elements by name (checked against what the joint needs)."""
        r = self.r
        el = j.find("coordinates")
        found = [] if el is None else _elements(el)
        for c in found:
            if c.tag != "Coordinate":
                raise r.unsupported(c, f"in the coordinates of {jtype} '{jname}'", "Coordinate")
        if count is not None and len(found) != count:
            raise r.error(j, f"{jtype} '{jname}' has {len(found)} coordinates",
                          valid=f"exactly {count} <Coordinate> elements")
        by_name = {}
        for c in found:
            cname = c.get("name")
            if not cname:
                raise r.error(c, "a Coordinate has no name", valid="a name")
            if cname in self.coordinates or cname in by_name:
                raise r.error(c, f"coordinate name '{cname}' is used twice",
                              valid="unique coordinate names")
            by_name[cname] = c
        if needed is not None:
            extra = [n for n in by_name if n not in needed]
            if extra:
                raise r.error(by_name[extra[0]], f"coordinate '{extra[0]}' of CustomJoint "
                              f"'{jname}' moves none of its TransformAxes",
                              valid="coordinates named in the SpatialTransform: "
                              + ", ".join(needed))
            for n in needed:
                if n not in by_name:
                    by_name[n] = None
                    self.notes.append(f"CustomJoint '{jname}': coordinate '{n}' has no "
                                      "<Coordinate> element; OpenSim's defaults are used "
                                      "(value 0, range [-10, 10])")
        return by_name

    def read_axes(self, j, jname: str, jtype: str, coords: list[str]) -> list[_Axis]:
        r = self.r
        if jtype != "CustomJoint":
            return [_Axis(name, kind, np.array(axis), coords[k], LinearFunction(1.0, 0.0), j)
                    for name, kind, axis, k in FIXED_TRANSFORMS[jtype]]
        st = j.find("SpatialTransform")
        if st is None:
            raise r.error(j, f"CustomJoint '{jname}' has no <SpatialTransform>",
                          valid="a SpatialTransform of six TransformAxes")
        by_name = {}
        for ta in _elements(st):
            if ta.tag != "TransformAxis" or ta.get("name") not in AXIS_NAMES:
                raise r.unsupported(ta, f"in the SpatialTransform of '{jname}'",
                                    "TransformAxis named " + ", ".join(AXIS_NAMES))
            by_name[ta.get("name")] = ta
        defaults = {"rotation1": _X, "rotation2": _Y, "rotation3": _Z, "translation1": _X,
                    "translation2": _Y, "translation3": _Z}
        axes = []
        for name in AXIS_NAMES:
            ta = by_name.get(name)
            kind = "rot" if name.startswith("rotation") else "trans"
            if ta is None:
                axes.append(_Axis(name, kind, np.array(defaults[name]), None, Constant(0.0), j))
                continue
            raw = r.vec(ta, "axis", 3, defaults[name])
            norm = float(np.linalg.norm(raw))
            if norm == 0.0:
                raise r.error(ta, f"TransformAxis '{name}' of '{jname}' has a zero axis",
                              valid="a non-zero axis")
            names = _names(_text(ta, "coordinates"))
            if len(names) > 1:
                raise r.unsupported(ta, f"with {len(names)} coordinates ({', '.join(names)})",
                                    "a TransformAxis of at most one coordinate")
            function = r.function_child(ta, f"TransformAxis '{name}'")
            if function is None:  # as OpenSim's SpatialTransform::connectToJoint
                function = LinearFunction(1.0, 0.0) if names else Constant(0.0)
            axes.append(_Axis(name, kind, raw / norm, names[0] if names else None, function,
                              ta))
        for start in (0, 3):  # as OpenSim's CustomJoint::extendFinalizeFromProperties
            a = [axes[start + k].axis for k in range(3)]
            if any(np.linalg.norm(np.cross(a[m], a[n])) < 1e-5
                   for m, n in ((0, 1), (0, 2), (1, 2))):
                raise r.error(st, f"CustomJoint '{jname}' has collinear "
                              + ("rotation" if start == 0 else "translation") + " axes",
                              valid="three independent axes of each kind")
        return axes

    def joint(self, j) -> None:
        r = self.r
        jtype, jname = j.tag, j.get("name", "?")
        r.check_parts(j, JOINT_PARTS if jtype == "CustomJoint" else JOINT_PARTS -
                      {"SpatialTransform"}, f"{jtype} '{jname}'")
        if r.flag(j, "reverse", False):
            raise r.unsupported(j, "with reverse = true", "joints with reverse = false")
        frames = j.find("frames")
        for fr in [] if frames is None else _elements(frames):
            if fr.tag != "PhysicalOffsetFrame":
                raise r.unsupported(fr, f"in the frames of {jtype} '{jname}'",
                                    "PhysicalOffsetFrame")
        parent = r.resolve(j, _text(j, "socket_parent_frame"), "socket_parent_frame")
        child = r.resolve(j, _text(j, "socket_child_frame"), "socket_child_frame")
        pb, X_PF = r.frame_pose(parent)
        cb, X_BM = r.frame_pose(child)
        if cb == "ground":
            raise r.unsupported(j, "with ground as its child", "ground as a parent only")
        if cb in self.body_joint:
            raise r.unsupported(j, f"closing a loop (body '{cb}' already has a joint)",
                                "a tree of joints (one joint per body)")
        if cb == pb:
            raise r.error(j, f"{jtype} '{jname}' joins body '{cb}' to itself",
                          valid="two different bodies")
        body = self.bodies[cb]
        # coordinates and axes
        if jtype == "CustomJoint":
            st = j.find("SpatialTransform")
            needed = []
            for ta in [] if st is None else _elements(st):
                for n in _names(_text(ta, "coordinates")):
                    if n not in needed:
                        needed.append(n)
            if not needed:
                raise r.error(j, f"CustomJoint '{jname}' moves no coordinate",
                              valid="1 to 6 coordinates (a WeldJoint for none)")
            celems = self.coordinates_of(j, jname, jtype, needed, None)
            order = needed
        else:
            count = max([k for *_, k in FIXED_TRANSFORMS[jtype]], default=-1) + 1
            celems = self.coordinates_of(j, jname, jtype, None, count)
            order = list(celems)
        axes = self.read_axes(j, jname, jtype, order)
        if jtype == "CustomJoint":
            self.notes += _simbody_caveats(jname, axes, order)
        if jtype in ("BallJoint", "FreeJoint"):
            self.angular.append((order[0], order[1], order[2]))
        jP = self.body_joint[pb]
        pending = self.body_in_joint[pb] * X_PF
        moving = [a for a in axes if a.coordinate is not None
                  and not isinstance(a.function, Constant)]
        carrier = {}
        for a in moving:  # the axis carrying each coordinate (the first identity one)
            if is_identity(a.function) and a.coordinate not in carrier:
                carrier[a.coordinate] = a.name
        kind_of = {}
        for a in axes:
            if a.coordinate is not None:
                kind_of.setdefault(a.coordinate, "rotational" if a.kind == "rot"
                                   else "translational")
        pin_joint_of = {}
        for cname in order:  # a massless leaf for a coordinate no axis carries
            if cname not in carrier:
                jm = (pin.JointModelRX() if kind_of[cname] == "rotational"
                      else pin.JointModelPX())
                self.add_joint(jP, jm, pin.SE3.Identity(), cname, j)
                pin_joint_of[cname] = cname
                if not any(a.coordinate == cname for a in moving):
                    self.notes.append(f"coordinate '{cname}' of {jtype} '{jname}' moves "
                                      "nothing (its axes' functions are constant): its mass "
                                      "matrix row is zero")
                else:
                    self.notes.append(f"coordinate '{cname}' of {jtype} '{jname}' is carried "
                                      "by no axis as the identity: it is a massless leaf "
                                      "joint of its own, its axes couplings on it")
        last = jP
        for a in [a for a in axes if a.kind == "trans"] + [a for a in axes if a.kind == "rot"]:
            if a.coordinate is None or isinstance(a.function, Constant):
                s = _value(a.function, 0.0)
                step = (pin.SE3(np.eye(3), s * a.axis) if a.kind == "trans"
                        else pin.SE3(_rotation(a.axis, s), np.zeros(3)))
                pending = pending * step
                continue
            if carrier.get(a.coordinate) == a.name:
                name = a.coordinate
                pin_joint_of[name] = name
            else:
                name = f"{jname}/{a.name}"
                self.axis_couplings.append((name, a.coordinate, a.function))
            last = self.add_joint(last, _pin_joint(a.kind, a.axis), pending, name, a.el)
            pending = pin.SE3.Identity()
        self.place_body(cb, body, last, pending * X_BM.inverse())
        for cname in order:
            self.coordinates[cname] = self.coordinate(celems.get(cname), cname, jname, jtype,
                                                      kind_of[cname], pin_joint_of[cname])

    def coordinate(self, c, cname: str, jname: str, jtype: str, kind: str,
                   pin_joint: str) -> OsimCoordinate:
        r = self.r
        if c is None:
            return OsimCoordinate(cname, jname, jtype, kind, 0.0, (-10.0, 10.0), False, False,
                                  pin_joint, None)
        r.check_parts(c, COORDINATE_PARTS, f"Coordinate '{cname}'")
        if r.flag(c, "prescribed", False):
            raise r.unsupported(c, "with prescribed = true (a coordinate moved by a function "
                                "of time)", "free or locked coordinates")
        lo, up = r.vec(c, "range", 2, (-10.0, 10.0))
        return OsimCoordinate(cname, jname, jtype, kind, r.num(c, "default_value", 0.0),
                              (float(lo), float(up)), r.flag(c, "locked", False),
                              r.flag(c, "clamped", False), pin_joint, c.sourceline)



def _read_bodies(r: _Reader, b: _Builder, set_el) -> dict[str, Any]:
    bodies = {}
    counts = {"geometry": 0, "wrap": 0}
    for el in _objects(r, set_el):
        if el.tag != "Body":
            raise r.unsupported(el, "in the BodySet", "Body")
        name = el.get("name")
        if not name or name == "ground" or name in bodies:
            raise r.error(el, f"body name '{name}' is empty, 'ground' or repeated",
                          valid="unique body names other than 'ground'")
        r.check_parts(el, BODY_PARTS, f"Body '{name}'")
        mass = r.num(el, "mass", 1.0)
        if mass < 0:
            raise r.error(el.find("mass"), f"body '{name}' has a negative mass {mass:g}",
                          valid="a mass >= 0 (kg)")
        com = r.vec(el, "mass_center", 3, (0.0, 0.0, 0.0))
        i6 = r.vec(el, "inertia", 6, (1.0, 1.0, 1.0, 0.0, 0.0, 0.0))
        Ic = np.array([[i6[0], i6[3], i6[4]], [i6[3], i6[1], i6[5]], [i6[4], i6[5], i6[2]]])
        moments = np.linalg.eigvalsh(Ic)
        tol = 1e-12 * max(1.0, float(np.max(np.abs(moments))))
        if (moments.min() < -tol or moments[0] + moments[1] < moments[2] - tol):
            b.notes.append(f"body '{name}' (line {el.sourceline}): its inertia "
                           f"{' '.join(f'{v:g}' for v in i6)} is not that of a rigid body "
                           "(principal moments "
                           f"{', '.join(f'{v:.4g}' for v in moments)} break the triangle "
                           "inequality); read as given, as OpenSim does")
        bodies[name] = (mass, com, Ic)
        _count_extras(r, el, counts)
    b.notes += _extras_notes(counts)
    return bodies


def _count_extras(r: _Reader, owner, counts: dict[str, int]) -> None:
    """Count the display geometry and wrap objects of a frame and of its components (other
    components of a body or frame raise)."""
    geo = owner.find("attached_geometry")
    if geo is not None:
        counts["geometry"] += len(_elements(geo))
    wraps = owner.find("WrapObjectSet")
    if wraps is not None:
        counts["wrap"] += len(_objects(r, wraps))
    comps = owner.find("components")
    for c in [] if comps is None else _elements(comps):
        if c.tag == "PhysicalOffsetFrame":
            _count_extras(r, c, counts)
        elif c.tag in SKELETAL:
            raise r.unsupported(c, "in a component list", "bodies in the BodySet, joints in "
                                "the JointSet")
        else:
            counts.setdefault(c.tag, 0)
            counts[c.tag] += 1


def _extras_notes(counts: dict[str, int]) -> list[str]:
    out = []
    if counts.get("geometry"):
        out.append(f"{counts['geometry']} display geometry elements (meshes, shapes) ignored")
    if counts.get("wrap"):
        out.append(f"{counts['wrap']} wrap objects ignored (muscle paths are not read here)")
    for k, v in counts.items():
        if k not in ("geometry", "wrap") and v:
            out.append(f"{v} <{k}> components of bodies or frames ignored")
    return out


def _topological(r: _Reader, joints: list, bodies: dict[str, Any]) -> list:
    """The joints in file order, each after the joint of its parent body."""
    child_of = {}
    owner: dict[str, Any] = {}
    for j in joints:
        child = r.resolve(j, _text(j, "socket_child_frame"), "socket_child_frame")
        parent = r.resolve(j, _text(j, "socket_parent_frame"), "socket_parent_frame")
        child_of[j] = (r.frame_pose(parent)[0], r.frame_pose(child)[0])
        cb = child_of[j][1]
        if cb in owner:
            raise r.unsupported(j, f"closing a loop (body '{cb}' is already the child of "
                                f"joint '{owner[cb].get('name')}')",
                                "a tree of joints (one joint per body)")
        owner[cb] = j
    placed, out, left = {"ground"}, [], list(joints)
    while left:
        ready = [j for j in left if child_of[j][0] in placed]
        if not ready:
            j = left[0]
            raise r.unsupported(j, f"hanging from body '{child_of[j][0]}', which no joint "
                                "connects to ground", "a tree of joints rooted at ground")
        j = ready[0]
        left.remove(j)
        out.append(j)
        placed.add(child_of[j][1])
    missing = [n for n in bodies if n not in placed]
    if missing:
        raise ModelFileError(r.fname, f"body '{missing[0]}' has no joint",
                             field=f"/bodyset/{missing[0]}",
                             valid="every body the child of one joint")
    return out


def _read_couplers(r: _Reader, set_el, coords: dict[str, OsimCoordinate],
                   notes: list[str]) -> dict[str, tuple[str, Any]]:
    out: dict[str, tuple[str, Any]] = {}
    for el in _objects(r, set_el):
        if el.tag not in CONSTRAINT_TYPES:
            raise r.unsupported(el, "(a constraint)", ", ".join(CONSTRAINT_TYPES))
        name = el.get("name", "?")
        r.check_parts(el, {"isEnforced", "isDisabled", "coupled_coordinates_function",
                           "independent_coordinate_names", "dependent_coordinate_name",
                           "scale_factor", "components"}, f"CoordinateCouplerConstraint "
                      f"'{name}'")
        enforced = r.flag(el, "isEnforced", not r.flag(el, "isDisabled", False))
        if not enforced:
            notes.append(f"CoordinateCouplerConstraint '{name}' is not enforced: ignored")
            continue
        ind = _names(_text(el, "independent_coordinate_names"))
        dep = _text(el, "dependent_coordinate_name")
        if len(ind) != 1:
            raise r.unsupported(el, f"with {len(ind)} independent coordinates",
                                "one independent coordinate")
        for n in (ind[0], dep):
            if n not in coords:
                raise r.error(el, f"CoordinateCouplerConstraint '{name}' names coordinate "
                              f"'{n}', which no joint has", valid=", ".join(coords))
        if dep == ind[0]:
            raise r.error(el, f"CoordinateCouplerConstraint '{name}' couples '{dep}' to "
                          "itself", valid="two different coordinates")
        if dep in out:
            raise r.unsupported(el, f"making '{dep}' dependent a second time",
                                "one coupler per dependent coordinate")
        if coords[dep].locked:
            raise r.unsupported(el, f"on the locked coordinate '{dep}'",
                                "couplers on free coordinates")
        fel = el.find("coupled_coordinates_function")
        f = None if fel is None else r.function_child(fel, "coupled_coordinates_function")
        if f is None:
            raise r.error(el, f"CoordinateCouplerConstraint '{name}' has no function",
                          valid=", ".join(FUNCTION_TYPES))
        out[dep] = (ind[0], scaled(r.num(el, "scale_factor", 1.0), f))
    return out


def read_osim_skeleton(path: str | Path) -> OsimSkeleton:
    """The skeleton of the OpenSim 4 model file ``path`` (module doc)."""
    file = Path(path)
    r = _Reader(file)
    m = r.model
    b = _Builder(r, m.get("name") or file.stem)
    notes = b.notes
    gravity = r.vec(m, "gravity", 3, (0.0, -9.80665, 0.0))
    units = _text(m, "length_units")
    if units and units.lower() not in ("meters", "meter", "m"):
        raise r.error(m.find("length_units"), f"length_units = '{units}'", valid="meters")
    counts: dict[str, int] = {"geometry": 0, "wrap": 0}
    bodies: dict[str, Any] = {}
    joint_set = constraint_set = None
    for c in _elements(m):
        if c.tag not in MODEL_PROPERTIES:
            notes.append(f"<{c.tag}> (line {c.sourceline}) ignored")
        elif c.tag == "BodySet":
            bodies = _read_bodies(r, b, c)
        elif c.tag == "JointSet":
            joint_set = c
        elif c.tag == "ConstraintSet":
            constraint_set = c
        elif c.tag == "Ground":
            _count_extras(r, c, counts)
        elif c.tag == "components":
            _count_extras(r, m, counts)
        elif c.tag in IGNORED_SETS:
            n = len(_objects(r, c))
            if n:
                word = IGNORED_SETS[c.tag]
                if n > 1:
                    word = _PLURALS.get(word, word + "s")
                notes.append(f"{n} {word} ({c.tag}) ignored: only the skeleton is read")
    notes += _extras_notes(counts)
    b.bodies = bodies
    joints = [] if joint_set is None else _objects(r, joint_set)
    for j in joints:
        if j.tag not in JOINT_TYPES:
            raise r.unsupported(j, "(a joint)", ", ".join(JOINT_TYPES))
    for j in _topological(r, joints, bodies):
        b.joint(j)
    model = b.model
    for jid, inertia in sorted(b.inertias.items()):
        if jid > 0:
            model.appendBodyToJoint(jid, inertia.pin(), pin.SE3.Identity())
    for name, jid, X in b.body_frames:
        model.addFrame(pin.Frame(name, jid, X, pin.FrameType.BODY), False)
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    if b.inertias.get(0) is not None and b.inertias[0].m > 0:
        notes.append("bodies welded to ground carry mass, which the dynamics leave out "
                     "(OpenSim counts it in its total mass)")
    coords = b.coordinates
    couplers = ({} if constraint_set is None else
                _read_couplers(r, constraint_set, coords, notes))
    couplings, joint_couplings, locked = _couplings(r, b, coords, couplers)
    cm_names = _independent_names(model, couplings, coords)
    mobility = _joint_order(model, coords)
    if any(c.clamped for c in coords.values()):
        notes.append("clamped coordinates: clamping limits OpenSim's setValue, not the "
                     "dynamics; ranges are in OsimSkeleton.coordinates")
    if locked:
        notes.append("locked coordinates held at their default values: "
                     + ", ".join(f"{c} = {v:g}" for c, v in locked.items()))
    if b.angular:
        notes.append("Ball/Free joints: the velocities here are the Euler angles' rates; "
                     "OpenSim's speeds are angular velocities (opensim_speed_matrix)")
    return OsimSkeleton(
        source=str(file), model=model, couplings=couplings, joint_couplings=joint_couplings,
        coordinate_names=cm_names, mobility_names=mobility, locked=locked,
        joint_of_coordinate={c: v.pin_joint for c, v in coords.items()},
        coordinates=dict(coords), coupled_coordinates=couplers,
        body_frames={name: name for name, _, _ in b.body_frames},
        angular_velocity_coordinates=list(b.angular), gravity=np.asarray(gravity, float),
        notes=notes)


def _joint_order(model: pin.Model, coords: dict[str, OsimCoordinate]) -> list[str]:
    """The coordinates in the order of their pin joints."""
    return sorted(coords, key=lambda c: model.getJointId(coords[c].pin_joint))


def _independent_names(model: pin.Model, couplings: list[Coupling],
                       coords: dict[str, OsimCoordinate]) -> list[str]:
    dependent = {c.dependent for c in couplings}
    return [c for c in _joint_order(model, coords) if coords[c].pin_joint not in dependent]


def _couplings(r: _Reader, b: _Builder, coords: dict[str, OsimCoordinate],
               couplers: dict[str, tuple[str, Any]]
               ) -> tuple[list[Coupling], list[Coupling], dict[str, float]]:
    """(all couplings, the joints' own, locked coordinates)."""
    resolved: dict[str, tuple[str | None, Any]] = {}

    def resolve(c: str, seen: tuple = ()) -> tuple[str | None, Any]:
        """c = F(root) with root an independent coordinate (F None: the identity), or
        (None, Constant)."""
        if c in resolved:
            return resolved[c]
        if c in seen:
            raise ModelFileError(r.fname, "coordinate couplers form a cycle: "
                                 + " -> ".join((*seen, c)), field="ConstraintSet",
                                 valid="couplers that end on independent coordinates")
        if coords[c].locked:
            out: tuple[str | None, Any] = (None, Constant(coords[c].default))
        elif c in couplers:
            ind, f = couplers[c]
            root, F = resolve(ind, (*seen, c))
            out = (root, composed(f, F))
            if root is None:
                out = (None, composed(f, F))
        else:
            out = (c, None)
        resolved[c] = out
        return out

    joint_couplings = [Coupling(joint, coords[c].pin_joint, f)
                       for joint, c, f in b.axis_couplings]
    order = _joint_order(b.model, coords)
    free = [c for c in order if resolve(c) == (c, None)]
    anchor = coords[free[0]].pin_joint if free else None

    def on(root: str | None) -> str:
        if root is not None:
            return coords[root].pin_joint
        if anchor is None:
            raise ModelFileError(r.fname, "every coordinate is locked or coupled to a locked "
                                 "one", field="coordinates", valid="at least one free "
                                 "coordinate")
        return anchor  # a Constant coupling ignores its independent coordinate

    couplings = []
    for c in order:
        root, F = resolve(c)
        if root != c:
            couplings.append(Coupling(coords[c].pin_joint, on(root),
                                      F if F is not None else LinearFunction(1.0, 0.0)))
    for joint, c, f in b.axis_couplings:
        root, F = resolve(c)
        couplings.append(Coupling(joint, on(root), composed(f, F)))
    locked = {c: coords[c].default for c in order if coords[c].locked}
    return couplings, joint_couplings, locked


__all__ = ["CONSTRAINT_TYPES", "FUNCTION_TYPES", "JOINT_TYPES", "Composed", "OsimCoordinate",
           "OsimSkeleton", "Polynomial", "Scaled", "composed", "read_osim_skeleton", "scaled"]
