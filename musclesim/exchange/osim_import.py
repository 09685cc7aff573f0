"""Read an OpenSim 4 model file (``.osim``) into a musclesim model.

``musclesim.load_model("model.osim")`` calls :func:`load_osim`. The file is converted into the
files musclesim reads (URDF, muscle and path-point tables, model TOML; :func:`convert_osim`),
which are then loaded as any model; ``convert_osim(path, folder)`` leaves an editable copy.

The subset read is the one :mod:`.osim_export` writes:

* ``Ground``, ``Body`` (mass, mass_center, inertia), ``PhysicalOffsetFrame`` (also chained);
* ``PinJoint`` s forming one serial chain from ground, one ``Coordinate`` each (its name becomes
  the musclesim joint name; ``range`` the joint range; ``default_value`` the standing
  posture), every joint turning about OpenSim -z in ground (musclesim +y, so that coordinate
  values are musclesim's q);
* ``DeGrooteFregly2016Muscle`` with a ``GeometryPath`` of fixed ``PathPoint`` s, with musclesim's
  curve settings (no fibre damping, active_force_width_scale = 1,
  passive_fiber_strain_at_one_norm_force = 0.6, compliant tendon, activation dynamics on);
  F0 = max_isometric_force / legs;
* one ``ExpressionBasedCoordinateForce`` on the contact coordinate of the form
  ``max(0,-K*q-C*qdot)*(1-step(q))`` (the heel spring, stiffness K, damping C);
* at most one ``ExpressionBasedCoordinateForce`` per coordinate of the passive-moment form
  ``L*(k1*exp(k2*(q-theta2))+k3*exp(k4*(q-theta1)))`` (``PASSIVE_LAW``: the passive joint
  moments, per-leg constants k1 L/legs, k2, k3 L/legs, k4, theta1, theta2, enabled); without
  such forces the settings comment's constants are read as disabled;
* the ``Marker`` "heel" (the heel point); other markers are ignored;
* gravity (0, -g, 0); display geometry (``Cylinder``, ``Sphere``, ``Brick`` become URDF visuals;
  other shapes, e.g. meshes, are skipped);
* the ``musclesim-settings`` XML comment (TOML) the exporter writes: bilateral factor ``legs``,
  joint roles, activation equation and a_min, standing activation, friction coefficient,
  passive moments, muscle kinds. Without it (e.g. a file re-saved by OpenSim, which drops
  comments): legs = 1 (each actuator is the whole force: the same dynamics, tendon-force
  states twice as large), roles by chain order (contact, ankle, knee, hip), Eq. 32 with the
  first muscle's activation/deactivation time constants, a_min = 0.02, standing activation
  0.05, no friction limit.

Everything else raises :class:`~musclesim.errors.ModelFileError` naming the element, its name,
its line in the file and what is supported; components of classes outside the subset are
listed all at once, in file order, before anything is converted (:mod:`.osim_inventory`), and
OpenSim's class-qualified tags (``<HuntCrossleyForce::ContactParametersSet>``) are read, not
called malformed. Outside the subset: other joint types (``CustomJoint`` with its spline
couplings, ``WeldJoint``, ...), constraints (``CoordinateCouplerConstraint``, ...), wrapping
(``WrapCylinder``/``WrapSphere``/``WrapEllipsoid``/``WrapTorus``, ``PathWrap``),
``ConditionalPathPoint``, ``MovingPathPoint``, other path types, other muscle and force
classes (``Thelen2003Muscle``, ``Millard2012EquilibriumMuscle``, ``CoordinateLimitForce``, ...),
contact geometry and contact forces (``ContactSphere``, ``ContactHalfSpace``,
``HuntCrossleyForce``, ...), controllers, probes, extra components, locked or prescribed
coordinates, branching chains, out-of-plane joint axes, and malformed XML.
"""

from __future__ import annotations

import csv
import hashlib
import io
import logging
import math
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from ..errors import ModelFileError
from .frames import MS_FROM_OSIM, matrix_from_body_xyz, rpy_from_matrix, snap
from .osim_export import HEEL_MARKER_NAME, SETTINGS_MARKER
from .osim_inventory import unread_components
from .osim_xml import OsimReader, _elements, _objects, _text
from .toml_text import dumps

log = logging.getLogger("musclesim.exchange.osim_import")

M_OS = MS_FROM_OSIM.T  # v_osim = M_OS @ v_ms
ROLES = ("contact", "ankle", "knee", "hip")

SUPPORTED = ("Ground, Body, PhysicalOffsetFrame, PinJoint (a serial chain from ground about "
             "OpenSim -z), DeGrooteFregly2016Muscle with fixed PathPoints, one "
             "ExpressionBasedCoordinateForce (the heel spring), Markers, display geometry")
"""What the importer reads, for error messages."""

EMPTY_SETS = {"ControllerSet": "a controller", "ConstraintSet": "a constraint",
              "ContactGeometrySet": "contact geometry", "ProbeSet": "a probe",
              "ComponentSet": "an extra component"}
MODEL_IGNORED = {"credits", "publications", "assembly_accuracy", "ModelVisualPreferences",
                 "FrameGeometry", "defaults"}
DISPLAY_SHAPES = {"Cylinder", "Sphere", "Brick"}
OTHER_DISPLAY = {"Mesh", "Ellipsoid", "Cone", "Torus", "Arrow", "Line", "FrameGeometry",
                 "LineGeometry", "ArrowGeometry"}

_NUM = r"[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?"
HEEL_LAW = re.compile(rf"^max\(0(?:\.0*)?,-({_NUM})\*q-({_NUM})\*qdot\)\*\(1-step\(q\)\)$")
HEEL_FORM = "max(0,-K*q-C*qdot)*(1-step(q)) (K, C >= 0 numbers)"
_SNUM = rf"-?{_NUM}"
PASSIVE_LAW = re.compile(rf"^([0-9]+)\*\(({_SNUM})\*exp\(({_SNUM})\*\(q([-+]{_NUM})\)\)"
                         rf"([-+]{_NUM})\*exp\(({_SNUM})\*\(q([-+]{_NUM})\)\)\)$")
"""A passive joint moment as :func:`.osim_export.passive_expression` writes it:
``L*(k1*exp(k2*(q-theta2))+k3*exp(k4*(q-theta1)))``."""

DEGROOTE = {  # property -> (OpenSim default, required value or None (any), what musclesim has)
    "max_isometric_force": (1000.0, None, ""),
    "optimal_fiber_length": (0.1, None, ""),
    "tendon_slack_length": (0.2, None, ""),
    "pennation_angle_at_optimal": (0.0, None, ""),
    "max_contraction_velocity": (10.0, None, ""),
    "tendon_strain_at_one_norm_force": (0.049, None, ""),
    "activation_time_constant": (0.015, None, ""),
    "deactivation_time_constant": (0.06, None, ""),
    "fiber_damping": (0.0, 0.0, "musclesim's fibre has no damping"),
    "active_force_width_scale": (1.0, 1.0, "musclesim's active force-length curve is not "
                                 "widened"),
    "passive_fiber_strain_at_one_norm_force": (0.6, 0.6, "musclesim's passive curve has e0 = "
                                               "0.6"),
}
DEGROOTE_FLAGS = {  # boolean property -> (value musclesim needs, why)
    "ignore_tendon_compliance": (False, "musclesim's tendon is compliant, its force a state"),
    "ignore_activation_dynamics": (False, "musclesim has activation dynamics"),
    "ignore_passive_fiber_force": (False, "musclesim's fibre has a passive force"),
    "appliesForce": (True, "every musclesim muscle applies its force"),
}
DEGROOTE_IGNORED = {"min_control", "max_control", "optimal_force", "default_activation",
                    "default_normalized_tendon_force", "tendon_compliance_dynamics_mode",
                    "activation_dynamics_smoothing", "FrameGeometry"}


@dataclass
class _Body:
    name: str
    el: Any
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # OpenSim body frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))  # link origin, body frame


@dataclass
class _Joint:
    name: str  # the coordinate's name (musclesim joint name)
    el: Any
    parent: str
    child: str
    R_parent: np.ndarray  # joint frame in the parent body (OpenSim axes)
    t_parent: np.ndarray
    R_child: np.ndarray
    t_child: np.ndarray
    lower: float
    upper: float
    default: float


@dataclass
class _Muscle:
    name: str
    el: Any
    props: dict[str, float]
    points: list[tuple[str, np.ndarray, int]]  # (body, location in body frame, line)


class _Reader(OsimReader):
    """One pass over the XML: component paths, frames, and the supported elements."""

    READER = "musclesim's OpenSim importer"

    def unsupported(self, el, what: str = "", valid: str = SUPPORTED) -> ModelFileError:
        return super().unsupported(el, what, valid)

    def frame_pose(self, el, seen: tuple = ()) -> tuple[str, np.ndarray, np.ndarray]:
        """(body, R, t) of a physical frame: its orientation and origin in its body's frame."""
        if el.tag == "Ground":
            return "ground", np.eye(3), np.zeros(3)
        if el.tag == "Body":
            return el.get("name"), np.eye(3), np.zeros(3)
        if el.tag != "PhysicalOffsetFrame":
            raise self.unsupported(el, "as a frame ", valid="Ground, Body, PhysicalOffsetFrame")
        if el in seen:
            raise self.error(el, "PhysicalOffsetFrames form a cycle", valid="a tree of frames")
        allowed = {"socket_parent", "translation", "orientation", "FrameGeometry",
                   "attached_geometry", "components", "WrapObjectSet"}
        for c in _elements(el):
            if c.tag not in allowed:
                raise self.unsupported(c, f"inside PhysicalOffsetFrame '{el.get('name')}' ",
                                       valid=", ".join(sorted(allowed)))
        _check_no_wrap_objects(self, el)
        parent = self.resolve(el, _text(el, "socket_parent"), "socket_parent")
        body, R0, t0 = self.frame_pose(parent, (*seen, el))
        t = self.vec(el, "translation", 3, (0.0, 0.0, 0.0))
        R = matrix_from_body_xyz(self.vec(el, "orientation", 3, (0.0, 0.0, 0.0)))
        return body, snap(R0 @ R), t0 + R0 @ t


# --- reading the model -------------------------------------------------------------------------
def _refuse_unread(reader: _Reader) -> None:
    """One error naming every component of a class the importer does not read, in file order
    (:mod:`.osim_inventory`); the row is the first one's line."""
    unread = unread_components(reader.model, reader.where)
    if not unread:
        return
    n = len(unread)
    head = (f"{unread[0].describe().split(': ', 1)[1]} is not supported by musclesim's OpenSim "
            "importer" if n == 1 else f"{n} components are not supported by musclesim's "
            "OpenSim importer (in file order):\n  " + "\n  ".join(u.describe() for u in unread)
            + "\n")
    head += ("\n(such a model is not converted into the jumper's model files; its equations of "
             "motion, with contact spheres and actuators, are musclesim.exchange.OsimSystem("
             "file), which any musclesim.ocp.Problem can use — examples/gait_model.py; its "
             "parts: read_osim_skeleton, read_osim_paths, read_osim_muscles, "
             "read_osim_contacts — docs/opensim.md)")
    raise ModelFileError(reader.fname, head, row=unread[0].line, field=unread[0].path,
                         valid=SUPPORTED)


def _read_settings(reader: _Reader) -> dict:
    for node in reader.tree.getroot().iter(etree.Comment):
        text = (node.text or "").lstrip()
        if not text.startswith(SETTINGS_MARKER):
            continue
        body = text.split("\n", 1)[1] if "\n" in text else ""
        try:
            return tomllib.loads(body)
        except tomllib.TOMLDecodeError as exc:
            raise ModelFileError(reader.fname, f"the {SETTINGS_MARKER} comment is not valid "
                                 f"TOML: {exc}", row=node.sourceline, field=SETTINGS_MARKER,
                                 valid="TOML as musclesim's exporter writes it") from None
    return {}


def _read_bodies(reader: _Reader, set_el) -> tuple[dict[str, _Body], list]:
    bodies: dict[str, _Body] = {}
    geometry_owners = []  # frames carrying display geometry
    allowed = {"mass", "mass_center", "inertia", "FrameGeometry", "attached_geometry",
               "components", "WrapObjectSet"}
    for b in _objects(reader, set_el):
        if b.tag != "Body":
            raise reader.unsupported(b, "in the BodySet ", valid="Body")
        name = b.get("name")
        if not name or name == "ground" or name in bodies:
            raise reader.error(b, f"body name '{name}' is empty, 'ground' or repeated",
                               valid="unique body names other than 'ground'")
        for c in _elements(b):
            if c.tag not in allowed:
                raise reader.unsupported(c, f"inside Body '{name}' ",
                                         valid=", ".join(sorted(allowed)))
        _check_no_wrap_objects(reader, b)
        mass = reader.num(b, "mass", rule="pos")
        com = reader.vec(b, "mass_center", 3, (0.0, 0.0, 0.0))
        i6 = reader.vec(b, "inertia", 6, (0.0,) * 6)
        inertia = np.array([[i6[0], i6[3], i6[4]], [i6[3], i6[1], i6[5]],
                            [i6[4], i6[5], i6[2]]])
        bodies[name] = _Body(name, b, mass, com, inertia)
        geometry_owners.append(b)
        geometry_owners += _component_frames(reader, b, name)
    return bodies, geometry_owners


def _check_no_wrap_objects(reader: _Reader, frame) -> None:
    """A frame's WrapObjectSet must be empty (OpenSim writes an empty one on every frame)."""
    wraps = frame.find("WrapObjectSet")
    if wraps is not None:
        objs = _objects(reader, wraps)
        if objs:
            raise reader.unsupported(objs[0], "(a wrapping surface) ",
                                     valid="muscle paths of fixed PathPoints, no wrapping")


def _component_frames(reader: _Reader, owner, owner_name: str) -> list:
    """PhysicalOffsetFrames in ``owner``'s <components> (recursively); anything else raises."""
    out = []
    comps = owner.find("components")
    if comps is None:
        return out
    for c in _elements(comps):
        if c.tag != "PhysicalOffsetFrame":
            what = "(contact geometry) " if c.tag.startswith("Contact") else ""
            raise reader.unsupported(c, f"{what}in the components of '{owner_name}' ",
                                     valid="PhysicalOffsetFrame (e.g. carrying display "
                                     "geometry)")
        out.append(c)
        out += _component_frames(reader, c, c.get("name", "?"))
    return out


def _read_joints(reader: _Reader, set_el, bodies: dict[str, _Body]) -> list[_Joint]:
    joints = []
    allowed = {"socket_parent_frame", "socket_child_frame", "coordinates", "frames",
               "components"}
    for j in _objects(reader, set_el):
        if j.tag != "PinJoint":  # listed first by _refuse_unread; kept for direct callers
            raise reader.unsupported(j, valid="PinJoint (one rotational coordinate)")
        jname = j.get("name", "?")
        for c in _elements(j):
            if c.tag not in allowed:
                raise reader.unsupported(c, f"inside PinJoint '{jname}' ",
                                         valid=", ".join(sorted(allowed)))
        frames = j.find("frames")
        for fr in [] if frames is None else _elements(frames):
            if fr.tag != "PhysicalOffsetFrame":
                raise reader.unsupported(fr, f"in the frames of PinJoint '{jname}' ",
                                         valid="PhysicalOffsetFrame")
        _component_frames(reader, j, jname)
        coords_el = j.find("coordinates")
        coords = [] if coords_el is None else _elements(coords_el)
        if len(coords) != 1 or coords[0].tag != "Coordinate":
            raise reader.error(j, f"PinJoint '{jname}' has {len(coords)} coordinates",
                               valid="exactly one <Coordinate>")
        c = coords[0]
        cname = c.get("name")
        if not cname:
            raise reader.error(c, "a Coordinate has no name", valid="a name")
        _check_coordinate(reader, c, cname)
        lo, up = reader.vec(c, "range", 2, (-10.0, 10.0))
        if not lo < up:
            raise reader.error(c.find("range"), f"coordinate '{cname}': range lower {lo:g} is "
                               f"not below upper {up:g}", valid="lower < upper (rad)")
        default = reader.num(c, "default_value", 0.0)
        parent = reader.resolve(j, _text(j, "socket_parent_frame"), "socket_parent_frame")
        child = reader.resolve(j, _text(j, "socket_child_frame"), "socket_child_frame")
        pb, Rp, tp = reader.frame_pose(parent)
        cb, Rc, tc = reader.frame_pose(child)
        if cb == "ground":
            raise reader.error(j, f"PinJoint '{jname}' has ground as its child",
                               valid="a chain rooted at ground (ground is a parent)")
        joints.append(_Joint(cname, j, pb, cb, Rp, tp, Rc, tc, float(lo), float(up),
                             default))
    return joints


def _check_coordinate(reader: _Reader, c, cname: str) -> None:
    allowed = {"default_value", "default_speed_value", "range", "clamped", "locked",
               "prescribed_function", "prescribed", "is_free_to_satisfy_constraints",
               "motion_type", "components"}
    for p in _elements(c):
        if p.tag not in allowed:
            raise reader.unsupported(p, f"inside Coordinate '{cname}' ",
                                     valid=", ".join(sorted(allowed)))
    if reader.flag(c, "locked", False):
        raise reader.error(c.find("locked"), f"coordinate '{cname}' is locked",
                           valid="locked = false (musclesim has no locked coordinates)")
    pf = c.find("prescribed_function")
    if reader.flag(c, "prescribed", False) and pf is not None and _elements(pf):
        raise reader.unsupported(_elements(pf)[0], f"(coordinate '{cname}' prescribed by a "
                                 "function) ", valid="prescribed = false")


def _chain(reader: _Reader, joints: list[_Joint], bodies: dict[str, _Body]) -> list[_Joint]:
    """The joints in order from ground; raise unless they form one serial chain."""
    by_parent: dict[str, list[_Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    for parent, js in by_parent.items():
        if len(js) > 1:
            raise reader.error(js[1].el, f"joints {', '.join(x.el.get('name') for x in js)} all "
                               f"hang from '{parent}': a branching tree",
                               valid="a serial chain (one joint per parent body)")
    children = [j.child for j in joints]
    for b in bodies:
        if children.count(b) != 1:
            raise reader.error(bodies[b].el, f"body '{b}' is the child of {children.count(b)} "
                               "joints", valid="every body the child of exactly one PinJoint")
    order, at = [], "ground"
    while at in by_parent:
        j = by_parent[at][0]
        order.append(j)
        at = j.child
        if len(order) > len(joints):
            break
    if len(order) != len(joints):
        loose = next(j for j in joints if j not in order)
        raise reader.error(loose.el, f"joint '{loose.el.get('name')}' is not on the chain "
                           "from ground", valid="a serial chain rooted at ground")
    names = [j.name for j in order]
    for n in names:
        if names.count(n) > 1 or n in bodies or n == "ground":
            j = order[names.index(n)]
            raise reader.error(j.el, f"coordinate name '{n}' is repeated or names a body",
                               valid="unique coordinate names")
    return order


def _check_planar(reader: _Reader, chain: list[_Joint], bodies: dict[str, _Body]) -> None:
    """Every joint axis (z of its frames) must be OpenSim -z in ground at q = 0."""
    world = {"ground": np.eye(3)}
    for j in chain:
        W = world[j.parent] @ j.R_parent
        axis = W[:, 2]
        if np.max(np.abs(axis - np.array([0.0, 0.0, -1.0]))) > 1e-9:
            raise reader.error(j.el, f"PinJoint '{j.el.get('name')}' turns about "
                               f"({axis[0]:.6g}, {axis[1]:.6g}, {axis[2]:.6g}) in ground",
                               valid="every joint turning about OpenSim -z (musclesim's +y, "
                               "to the subject's left: the planar model's positive rotations; "
                               "orient the PinJoint frames e.g. with orientation = pi 0 0)")
        world[j.child] = snap(W @ j.R_child.T)
        bodies[j.child].origin = j.t_child


def _read_forces(reader: _Reader, set_el) -> tuple[list[_Muscle], list]:
    muscles, coordinate_forces = [], []
    for f in _objects(reader, set_el):
        if f.tag == "DeGrooteFregly2016Muscle":
            muscles.append(_read_muscle(reader, f))
        elif f.tag == "ExpressionBasedCoordinateForce":
            coordinate_forces.append(f)
        else:
            kind = "muscle model " if f.tag.endswith("Muscle") else ""
            raise reader.unsupported(f, kind, valid="DeGrooteFregly2016Muscle (muscles), "
                                     "ExpressionBasedCoordinateForce (the heel spring)")
    names = [m.name for m in muscles]
    for m in muscles:
        if names.count(m.name) > 1:
            raise reader.error(m.el, f"muscle '{m.name}' appears twice", valid="unique names")
    return muscles, coordinate_forces


def _read_muscle(reader: _Reader, f) -> _Muscle:
    name = f.get("name")
    if not name:
        raise reader.error(f, "a muscle has no name", valid="a name")
    allowed = set(DEGROOTE) | set(DEGROOTE_FLAGS) | DEGROOTE_IGNORED | {"GeometryPath",
                                                                      "components"}
    for c in _elements(f):
        if c.tag not in allowed:
            if c.tag.endswith("Path"):
                raise reader.unsupported(c, f"(the path of muscle '{name}') ",
                                         valid="GeometryPath of fixed PathPoints")
            raise reader.unsupported(c, f"inside DeGrooteFregly2016Muscle '{name}' ",
                                     valid=", ".join(sorted(allowed)))
    comps = f.find("components")
    if comps is not None and _elements(comps):
        raise reader.unsupported(_elements(comps)[0], f"in the components of muscle '{name}' ",
                                 valid="no subcomponents")
    props = {}
    for p, (default, required, why) in DEGROOTE.items():
        rule = "nonneg" if p in ("pennation_angle_at_optimal", "fiber_damping") else "pos"
        v = reader.num(f, p, default, rule)
        if required is not None and abs(v - required) > 1e-12 * max(1.0, abs(required)):
            raise reader.error(f.find(p), f"muscle '{name}': {p} = {v:g} is not supported "
                               f"({why})", valid=f"{required:g}")
        props[p] = v
    if props["pennation_angle_at_optimal"] >= math.pi / 2:
        raise reader.error(f.find("pennation_angle_at_optimal"), f"muscle '{name}': pennation "
                           f"{props['pennation_angle_at_optimal']:g} rad is not below pi/2",
                           valid="0 <= pennation_angle_at_optimal < pi/2 (rad)")
    for p, (needed, why) in DEGROOTE_FLAGS.items():
        if reader.flag(f, p, needed) != needed:
            raise reader.error(f.find(p), f"muscle '{name}': {p} = {str(not needed).lower()} "
                               f"is not supported ({why})", valid=str(needed).lower())
    path = f.find("GeometryPath")
    if path is None:
        raise reader.error(f, f"muscle '{name}' has no <GeometryPath>",
                           valid="a GeometryPath of fixed PathPoints")
    points = []
    for c in _elements(path):
        if c.tag == "PathWrapSet":
            wraps = _objects(reader, c)
            if wraps:
                raise reader.unsupported(wraps[0], f"(wrapping of muscle '{name}') ",
                                         valid="fixed PathPoints, no wrapping")
        elif c.tag == "PathPointSet":
            for pp in _objects(reader, c):
                if pp.tag != "PathPoint":
                    raise reader.unsupported(pp, f"(a path point of muscle '{name}') ",
                                             valid="PathPoint (fixed in a frame)")
                for x in _elements(pp):
                    if x.tag not in ("socket_parent_frame", "location"):
                        raise reader.unsupported(x, f"inside PathPoint '{pp.get('name')}' ",
                                                 valid="socket_parent_frame, location")
                frame = reader.resolve(pp, _text(pp, "socket_parent_frame"),
                                       "socket_parent_frame")
                body, R, t = reader.frame_pose(frame)
                loc = reader.vec(pp, "location", 3)
                points.append((body, t + R @ loc, pp.sourceline))
        elif c.tag not in ("Appearance", "default_color", "display"):
            raise reader.unsupported(c, f"inside the GeometryPath of muscle '{name}' ",
                                     valid="PathPointSet, PathWrapSet (empty), Appearance")
    if len(points) < 2:
        raise reader.error(path, f"muscle '{name}' has {len(points)} path point(s)",
                           valid="at least two PathPoints (origin, insertion)")
    return _Muscle(name, f, props, points)


def _read_heel(reader: _Reader, forces: list, contact: str) -> tuple[float, float]:
    if not forces:
        raise reader.error(reader.model, "no ExpressionBasedCoordinateForce (the heel spring)",
                           valid=f"one on coordinate '{contact}' of the form {HEEL_FORM}")
    if len(forces) > 1:
        raise reader.unsupported(forces[1], "(a second coordinate force) ",
                                 valid="one ExpressionBasedCoordinateForce, the heel spring")
    f = forces[0]
    for c in _elements(f):
        if c.tag not in ("coordinate", "expression", "appliesForce"):
            raise reader.unsupported(c, "inside the ExpressionBasedCoordinateForce ",
                                     valid="coordinate, expression")
    if not reader.flag(f, "appliesForce", True):
        raise reader.error(f.find("appliesForce"), "the heel spring has appliesForce = false",
                           valid="true")
    coord = _text(f, "coordinate")
    if coord != contact:
        raise reader.error(f, f"the ExpressionBasedCoordinateForce acts on '{coord}'",
                           valid=f"the contact coordinate '{contact}' (the heel spring)")
    expr = re.sub(r"\s+", "", _text(f, "expression") or "")
    m = HEEL_LAW.match(expr)
    if m is None:
        raise reader.error(f.find("expression") if f.find("expression") is not None else f,
                           f"heel-spring expression '{expr}' is not of the supported form",
                           valid=HEEL_FORM)
    k, c = float(m.group(1)), float(m.group(2))
    if k <= 0:
        raise reader.error(f.find("expression"), f"heel-spring stiffness {k:g} must be positive",
                           valid=HEEL_FORM)
    return k, c


def _split_passive(reader: _Reader, forces: list, coords: list[str]) -> tuple[list, dict]:
    """The ExpressionBasedCoordinateForces of the passive-moment form (``PASSIVE_LAW``) by
    coordinate: (the other forces, {coordinate: (L, (k1, k2, k3, k4), (theta1, theta2))})."""
    rest, passive = [], {}
    for f in forces:
        m = PASSIVE_LAW.match(re.sub(r"\s+", "", _text(f, "expression") or ""))
        if m is None:
            rest.append(f)
            continue
        coord = _text(f, "coordinate")
        if coord not in coords:
            raise reader.error(f, f"the passive moment acts on '{coord}', not a coordinate",
                               valid=", ".join(coords))
        if coord in passive:
            raise reader.unsupported(f, f"(a second passive moment on '{coord}') ",
                                     valid="one passive-moment force per coordinate")
        for c in _elements(f):
            if c.tag not in ("coordinate", "expression", "appliesForce"):
                raise reader.unsupported(c, "inside the ExpressionBasedCoordinateForce ",
                                         valid="coordinate, expression")
        if not reader.flag(f, "appliesForce", True):
            raise reader.error(f.find("appliesForce"), f"the passive moment on '{coord}' has "
                               "appliesForce = false", valid="true (or remove the force)")
        v = [float(g) for g in m.groups()]
        passive[coord] = (v[0], (v[1], v[2], v[4], v[5]), (0.0 - v[6], 0.0 - v[3]))
    return rest, passive


def _passive_section(reader: _Reader, passive: dict, settings: dict, legs: int) -> dict | None:
    """``[passive_joint_moments]``: the law of the file's passive-moment forces (per leg), the
    source from the settings comment; without such forces the comment's constants, disabled
    (what OpenSim applies is what the forces say)."""
    old = dict(settings.get("passive_joint_moments", {}))
    if not passive:
        if not old:
            return None
        if old.get("enabled"):
            log.warning("%s: the %s comment has passive joint moments enabled but the file has "
                        "no passive-moment forces: read as disabled", reader.fname,
                        SETTINGS_MARKER)
        return {**old, "enabled": False}
    sec: dict = {"enabled": True, "source": old.get("source", f"{reader.fname}: "
                                                    "ExpressionBasedCoordinateForce")}
    for coord, (factor, k, th) in passive.items():
        scale = factor / legs
        sec[coord] = {"k": [k[0] * scale, k[1], k[2] * scale, k[3]], "theta": list(th)}
    return sec


def _read_markers(reader: _Reader, set_el) -> dict[str, tuple[str, np.ndarray]]:
    out = {}
    for mk in _objects(reader, set_el):
        if mk.tag != "Marker":
            raise reader.unsupported(mk, "in the MarkerSet ", valid="Marker")
        frame = reader.resolve(mk, _text(mk, "socket_parent_frame"), "socket_parent_frame")
        body, R, t = reader.frame_pose(frame)
        out[mk.get("name", "")] = (body, t + R @ reader.vec(mk, "location", 3))
    return out


def _visuals(reader: _Reader, owners: list) -> list[tuple]:
    """(body, kind, dims, rgba, R, t, name) of the display shapes a URDF can hold."""
    out = []
    for owner in owners:
        ag = owner.find("attached_geometry")
        if ag is None:
            continue
        body, R, t = reader.frame_pose(owner)
        for g in _elements(ag):
            if g.tag not in DISPLAY_SHAPES:
                if g.tag in OTHER_DISPLAY:
                    log.info("%s line %s: display %s '%s' not converted (display only)",
                             reader.fname, g.sourceline, g.tag, g.get("name"))
                    continue
                raise reader.unsupported(g, "as display geometry ",
                                         valid="Cylinder, Sphere, Brick (others are skipped)")
            color = reader.vec(g.find("Appearance"), "color", 3, (0.7, 0.7, 0.7)) \
                if g.find("Appearance") is not None else np.array([0.7, 0.7, 0.7])
            opacity = reader.num(g.find("Appearance"), "opacity", 1.0) \
                if g.find("Appearance") is not None else 1.0
            if g.tag == "Cylinder":
                dims: tuple = (reader.num(g, "radius", 0.5, "pos"),
                               2 * reader.num(g, "half_height", 0.5, "pos"))
            elif g.tag == "Sphere":
                dims = (reader.num(g, "radius", 1.0, "pos"),)
            else:
                dims = tuple(2 * reader.vec(g, "half_lengths", 3, (0.1, 0.1, 0.1)))
            out.append((body, g.tag, dims, (*color, opacity), R, t,
                        g.get("name") or f"{g.tag.lower()}{len(out)}"))
    return out


# --- writing musclesim's files -----------------------------------------------------------------
def _f(v: float) -> str:
    v = float(v)
    return "0" if v == 0.0 else repr(v)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


_CYL_Z_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Rx(-90 deg)


def _write_urdf(path: Path, name: str, chain: list[_Joint], bodies: dict[str, _Body],
                visuals: list) -> None:
    def link_point(body: str, p: np.ndarray) -> np.ndarray:
        o = bodies[body].origin if body != "ground" else np.zeros(3)
        return snap(MS_FROM_OSIM @ (np.asarray(p, float) - o), 1e-15)

    robot = etree.Element("robot", name=name)
    robot.append(etree.Comment(" Converted by musclesim from an OpenSim model: link frames are "
                               "the OpenSim body frames in musclesim axes ((x, y, z)_osim -> "
                               "(x, -z, y)), each moved to its parent joint's centre. "))
    links = {"ground": etree.SubElement(robot, "link", name="ground")}
    for j in chain:
        b = bodies[j.child]
        link = etree.SubElement(robot, "link", name=b.name)
        links[b.name] = link
        inertial = etree.SubElement(link, "inertial")
        etree.SubElement(inertial, "origin", xyz=_vec(link_point(b.name, b.com)), rpy="0 0 0")
        etree.SubElement(inertial, "mass", value=_f(b.mass))
        I = MS_FROM_OSIM @ b.inertia @ M_OS
        etree.SubElement(inertial, "inertia", ixx=_f(I[0, 0]), ixy=_f(I[0, 1]), ixz=_f(I[0, 2]),
                         iyy=_f(I[1, 1]), iyz=_f(I[1, 2]), izz=_f(I[2, 2]))
    for body, kind, dims, rgba, R, t, vname in visuals:
        Rv = MS_FROM_OSIM @ R @ (_CYL_Z_TO_Y if kind == "Cylinder" else np.eye(3))
        vis = etree.SubElement(links[body], "visual", name=vname)
        etree.SubElement(vis, "origin", xyz=_vec(link_point(body, t)),
                         rpy=_vec(rpy_from_matrix(snap(Rv))))
        geo = etree.SubElement(vis, "geometry")
        if kind == "Cylinder":
            etree.SubElement(geo, "cylinder", radius=_f(dims[0]), length=_f(dims[1]))
        elif kind == "Sphere":
            etree.SubElement(geo, "sphere", radius=_f(dims[0]))
        else:
            etree.SubElement(geo, "box", size=_vec(dims))
        mat = etree.SubElement(vis, "material", name=f"{vname}_mat")
        etree.SubElement(mat, "color", rgba=_vec(rgba))
    for j in chain:
        # child link frame (body frame moved to the joint centre) in the parent link frame
        R_pc = snap(j.R_parent @ j.R_child.T)
        origin = link_point(j.parent, j.t_parent)
        joint = etree.SubElement(robot, "joint", name=j.name, type="revolute")
        etree.SubElement(joint, "parent", link=j.parent)
        etree.SubElement(joint, "child", link=j.child)
        etree.SubElement(joint, "origin", xyz=_vec(origin),
                         rpy=_vec(rpy_from_matrix(snap(MS_FROM_OSIM @ R_pc @ M_OS))))
        axis = snap(MS_FROM_OSIM @ j.R_child[:, 2])
        etree.SubElement(joint, "axis", xyz=_vec(axis))
        etree.SubElement(joint, "limit", lower=_f(j.lower), upper=_f(j.upper), effort="10000",
                         velocity="100")
    tree = etree.ElementTree(robot)
    etree.indent(tree, space="  ")
    _write(path, etree.tostring(tree, xml_declaration=True, encoding="UTF-8",
                                pretty_print=True).decode("utf-8"))


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file renamed over it), so that a
    concurrent load of the same converted model never reads a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _csv(path: Path, header: list[str], rows: list[list]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_f(v) if isinstance(v, float) else v for v in r])
    _write(path, buf.getvalue())


def _degrees(rad: float) -> float:
    """``rad`` in degrees, as the shortest decimal that musclesim's reader (deg x pi/180)
    turns back into exactly ``rad`` (11.0 rather than 10.999999999999998), if there is one."""
    deg = rad / (math.pi / 180.0)
    for digits in range(16):
        d = round(deg, digits)
        if d * (math.pi / 180.0) == rad:
            return d
    return deg


def convert_osim(path: str | Path, out_dir: str | Path) -> Path:
    """Convert an OpenSim model file into musclesim's model files in ``out_dir``.

    Writes ``<stem>.toml``, ``urdf/<stem>.urdf``, ``muscles/muscles.csv`` and
    ``muscles/path_points.csv`` (an editable musclesim model); returns the TOML's path. Raises
    :class:`~musclesim.errors.ModelFileError` on anything outside the supported subset (see
    the module doc).
    """
    path = Path(path)
    reader = _Reader(path)
    _refuse_unread(reader)
    settings = _read_settings(reader)
    model_el = reader.model
    sections: dict[str, Any] = {}
    gravity = np.array([0.0, -9.80665, 0.0])
    bodies: dict[str, _Body] = {}
    geometry_owners: list = []
    joints: list[_Joint] = []
    muscles: list[_Muscle] = []
    coordinate_forces: list = []
    markers: dict[str, tuple[str, np.ndarray]] = {}
    ground = None
    for c in _elements(model_el):
        tag = c.tag
        if tag in sections:
            raise reader.error(c, f"<{tag}> appears twice", valid="once")
        sections[tag] = c
    for tag, c in sections.items():
        if tag == "Ground":
            ground = c
        elif tag == "gravity":
            gravity = reader.vec(model_el, "gravity", 3)
        elif tag in ("length_units", "force_units"):
            want = "meters" if tag == "length_units" else "N"
            if (c.text or "").strip() not in (want, "m" if want == "meters" else "N"):
                raise reader.error(c, f"<{tag}> = '{(c.text or '').strip()}'", valid=want)
        elif tag in EMPTY_SETS:
            objs = _objects(reader, c)
            if objs:
                raise reader.unsupported(objs[0], f"({EMPTY_SETS[tag]}) ",
                                         valid=f"an empty {tag}; the importer reads {SUPPORTED}")
        elif tag == "components":
            if _elements(c):
                raise reader.unsupported(_elements(c)[0], "(a model component) ",
                                         valid=SUPPORTED)
        elif tag in MODEL_IGNORED or tag in ("BodySet", "JointSet", "ForceSet", "MarkerSet"):
            continue
        else:
            raise reader.unsupported(c, "in <Model> ", valid=SUPPORTED)
    if ground is not None:
        for c in _elements(ground):
            if c.tag not in ("FrameGeometry", "attached_geometry", "components",
                             "WrapObjectSet"):
                raise reader.unsupported(c, "inside Ground ", valid="display geometry")
        _check_no_wrap_objects(reader, ground)
        geometry_owners += [ground, *_component_frames(reader, ground, "ground")]
    if "BodySet" in sections:
        bodies, owners = _read_bodies(reader, sections["BodySet"])
        geometry_owners += owners
    if "JointSet" in sections:
        joints = _read_joints(reader, sections["JointSet"], bodies)
    if not joints:
        raise reader.error(model_el, "the model has no joints", valid="a chain of PinJoints")
    for j in joints:
        for b in (j.parent, j.child):
            if b != "ground" and b not in bodies:
                raise reader.error(j.el, f"joint frame on '{b}', which is not a Body",
                                   valid="Ground or a Body of the BodySet")
    for fr in (f for j in joints for f in
               (_elements(j.el.find("frames")) if j.el.find("frames") is not None else [])):
        if fr.find("attached_geometry") is not None:
            geometry_owners.append(fr)
    chain = _chain(reader, joints, bodies)
    _check_planar(reader, chain, bodies)
    if "ForceSet" in sections:
        muscles, coordinate_forces = _read_forces(reader, sections["ForceSet"])
    if not muscles:
        raise reader.error(model_el, "the model has no DeGrooteFregly2016Muscle",
                           valid="at least one muscle")
    if "MarkerSet" in sections:
        markers = _read_markers(reader, sections["MarkerSet"])
    if abs(gravity[0]) > 0 or abs(gravity[2]) > 0 or not gravity[1] < 0:
        raise reader.error(sections.get("gravity", model_el), f"gravity {tuple(gravity)} is not "
                           "along -y", valid="(0, -g, 0) with g > 0")

    coord_names = [j.name for j in chain]
    roles = settings.get("joints")
    if roles is None:
        if len(chain) != 4:
            raise reader.error(model_el, f"the chain has {len(chain)} joints and the file has "
                               f"no {SETTINGS_MARKER} comment naming their roles",
                               valid="4 PinJoints from ground: contact (toe hinge), ankle, "
                               "knee, hip")
        roles = dict(zip(ROLES, coord_names, strict=True))
    for r in ROLES:
        if roles.get(r) not in coord_names:
            raise ModelFileError(reader.fname, f"{SETTINGS_MARKER}: [joints] {r} = "
                                 f"'{roles.get(r)}' is not a coordinate", field=f"joints.{r}",
                                 valid=", ".join(coord_names))
    contact = roles["contact"]
    coordinate_forces, passive = _split_passive(reader, coordinate_forces, coord_names)
    k_heel, c_heel = _read_heel(reader, coordinate_forces, contact)

    mset = settings.get("model", {})
    legs = mset.get("legs", 1)
    if not isinstance(legs, int) or legs < 1:
        raise ModelFileError(reader.fname, f"{SETTINGS_MARKER}: legs = {legs!r}",
                             field="model.legs", valid="1 or 2")
    name = str(model_el.get("name") or mset.get("name") or path.stem)

    if HEEL_MARKER_NAME in markers:
        hbody, hp = markers[HEEL_MARKER_NAME]
        heel_link = hbody
        o = bodies[hbody].origin if hbody != "ground" else np.zeros(3)
        heel_point = [float(v) for v in snap(MS_FROM_OSIM @ (hp - o), 1e-15)]
    elif "heel_spring" in settings:
        heel_link = settings["heel_spring"].get("heel_link")
        heel_point = settings["heel_spring"].get("heel_point_m")
    else:
        raise reader.error(model_el, f"no Marker '{HEEL_MARKER_NAME}' (the heel point of the "
                           "heel spring)", valid=f"a Marker named '{HEEL_MARKER_NAME}' on the "
                           "foot")

    act_set = settings.get("activation", {})
    first = muscles[0].props
    activation = {"equation": act_set.get("equation", "eq32"),
                  "tau_rise_s": act_set.get("tau_rise_s", first["activation_time_constant"]),
                  "tau_fall_s": act_set.get("tau_fall_s", first["deactivation_time_constant"]),
                  "a_min": act_set.get("a_min", 0.02)}
    default = {j.name: j.default for j in chain}
    standing = {"ankle_dorsiflexion_deg": _degrees(default[roles["ankle"]]),
                "knee_flexion_deg": _degrees(-default[roles["knee"]]),
                "hip_flexion_deg": _degrees(default[roles["hip"]]),
                "uniaxial_activation": settings.get("standing", {}).get("uniaxial_activation",
                                                                        0.05)}

    out = Path(out_dir)
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem) or "model"
    urdf_rel, muscles_rel, points_rel = (f"urdf/{stem}.urdf", "muscles/muscles.csv",
                                         "muscles/path_points.csv")
    _write_urdf(out / urdf_rel, name, chain, bodies, _visuals(reader, geometry_owners))

    extra = settings.get("muscles", {})
    header = ["name", "kind", "max_isometric_force_N", "max_isometric_force_nominal_N",
              "optimal_fiber_length_m", "tendon_slack_length_m", "pennation_at_optimal_deg",
              "max_contraction_velocity_lM0_per_s", "tendon_strain_at_max_isometric_force",
              "source"]
    rows, prow = [], []
    for m in muscles:
        e = extra.get(m.name, {}) if isinstance(extra.get(m.name), dict) else {}
        p = m.props
        nominal = e.get("max_isometric_force_nominal_N")
        rows.append([m.name, e.get("kind", ""), p["max_isometric_force"] / legs,
                     "" if nominal is None else float(nominal), p["optimal_fiber_length"],
                     p["tendon_slack_length"], _degrees(p["pennation_angle_at_optimal"]),
                     p["max_contraction_velocity"], p["tendon_strain_at_one_norm_force"],
                     e.get("source", f"{path.name}: {m.name}")])
        for k, (body, loc, _line) in enumerate(m.points, start=1):
            o = bodies[body].origin if body != "ground" else np.zeros(3)
            xyz = snap(MS_FROM_OSIM @ (loc - o), 1e-15)
            prow.append([m.name, k, body, *(float(v) for v in xyz)])
    _csv(out / muscles_rel, header, rows)
    _csv(out / points_rel, ["muscle", "order", "link", "x_m", "y_m", "z_m"], prow)

    data: dict[str, dict] = {
        "model": {"name": name, "urdf": urdf_rel, "muscles": muscles_rel,
                  "path_points": points_rel, "legs": legs, "gravity": float(-gravity[1])},
        "joints": {r: roles[r] for r in ROLES},
        "activation": activation,
        "heel_spring": {"stiffness_Nm_per_rad": k_heel, "damping_Nms_per_rad": c_heel,
                        "heel_link": heel_link, "heel_point_m": heel_point},
        "standing": standing,
    }
    if "ground" in settings:
        data["ground"] = dict(settings["ground"])
    passive_section = _passive_section(reader, passive, settings, legs)
    if passive_section is not None:
        data["passive_joint_moments"] = passive_section
    toml = out / f"{stem}.toml"
    _write(toml, f"# Converted by musclesim from {path.resolve()}; edit freely.\n" + dumps(data))
    return toml


def default_work_dir(path: Path) -> Path:
    """Where :func:`load_osim` writes the converted files: a folder in the temporary directory
    named by the file's content hash (kept, so the model's files stay readable)."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem) or "model"
    return Path(tempfile.gettempdir()) / "musclesim-osim" / f"{stem}-{digest}"


def load_osim(path: str | Path, work_dir: str | Path | None = None):
    """Load an OpenSim model file as a :class:`~musclesim.model.model.Model`.

    The file is converted by :func:`convert_osim` into ``work_dir`` (default
    :func:`default_work_dir`) and loaded from there. Raises
    :class:`~musclesim.errors.ModelFileError` naming the ``.osim`` file on unsupported or
    malformed content.
    """
    from ..model.description import load_description
    from ..model.model import Model

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(str(path), "file not found")
    out = Path(work_dir) if work_dir is not None else default_work_dir(path)
    toml = convert_osim(path, out)
    try:
        return Model(load_description(toml))
    except ModelFileError as exc:
        raise ModelFileError(str(path), f"the model converted from this file does not load: "
                             f"{exc}") from None
