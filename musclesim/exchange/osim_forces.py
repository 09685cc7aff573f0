"""The forces of an OpenSim model file besides its muscles and contacts that
:class:`~musclesim.exchange.osim_system.OsimSystem` models: ``CoordinateActuator`` s and
``CoordinateLimitForce`` s, and the reading of the file's ForceSet that finds them and refuses
every force it does not model.

* **CoordinateLimitForce** (:class:`CoordinateLimitForce`; OpenSim 4.6's
  ``calcLimitForce``): with w = pi/180 for a rotational coordinate (OpenSim's motion type:
  its limits, transition, stiffnesses and damping are per degree in the file) and w = 1 for a
  translational or coupled one, q_up = w upper_limit, q_low = w lower_limit, K_u =
  upper_stiffness / w, K_l = lower_stiffness / w, b = damping / w, dq = w transition, and
  Simbody's smooth step S(y0, y1, x0, x1; x) (y0 up to x0, y1 from x1, between them
  y0 + (y1 - y0) u^3 (10 - 15 u + 6 u^2), u = (x - x0)/(x1 - x0))::

      k_u(q) = S(0, K_u, q_up, q_up + dq; q),   k_l(q) = S(K_l, 0, q_low - dq, q_low; q)
      f = -k_u (q - q_up) + k_l (q_low - q) - b (k_u / K_u + k_l / K_l) qdot

  on its coordinate (a dependent one's through the coupling, G^T; a locked one's is absorbed
  by the lock: :meth:`OsimSystem.coordinate_limit_forces
  <musclesim.exchange.osim_system.OsimSystem.coordinate_limit_forces>`). The stiffness ramps
  up over the transition past each limit and the damping with it, so f is C2 in q. Outputs
  of OsimSystem: ``limit_forces`` (f, whether or not it applies), ``limit_powers`` (the
  damping's dissipated power, OpenSim's ``getPowerDissipation``); extras
  ``limit_force/<name>``. ``compute_dissipation_energy`` is read, but its energy (OpenSim's
  extra state, which feeds nothing back) is not a state there: integrate ``limit_powers``.
  Properties are checked (ModelFileError naming the element or property, its line and what
  is valid): stiffnesses and transition > 0, damping >= 0, lower_limit <= upper_limit, a
  coordinate of the model and not a Ball/Free joint's rotation. Checked against OpenSim 4.6
  in tests/test_osim_system_jumper.py (limit forces exact).
* **Coordinate actuators** (:class:`CoordinateActuator`): tau_k = F_opt,k u_k on their
  coordinate (OpenSim's ``CoordinateActuator``; control in [-1, 1] by default): the file's
  own (with their optimal force and control limits) and any a study adds.

Any other force in the file's ForceSet (an ``ExpressionBasedCoordinateForce``, a
``PointActuator``, another muscle class, ...) raises one ModelFileError naming each with its
line, in file order, rather than being left out of the dynamics (:data:`MODELLED_FORCES`,
:func:`_file_forces`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from ..errors import UsageError, closest


@dataclass(frozen=True)
class CoordinateActuator:
    """An ideal actuator on one coordinate: generalised force ``optimal_force`` x control
    (N m for a rotation, N for a translation), the control in [``min_control``,
    ``max_control``] (OpenSim's ``CoordinateActuator``)."""

    coordinate: str
    optimal_force: float
    min_control: float = -1.0
    max_control: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.optimal_force) and self.optimal_force > 0.0):
            raise UsageError(f"CoordinateActuator '{self.coordinate}': optimal_force must be "
                             f"finite and > 0, got {self.optimal_force}")
        if not self.min_control < self.max_control:
            raise UsageError(f"CoordinateActuator '{self.coordinate}': need min_control < "
                             f"max_control, got {self.min_control} and {self.max_control}")

    @property
    def control_name(self) -> str:
        return f"torque/{self.coordinate}"


def _step(y0: float, y1: float, x0: float, x1: float, x) -> Any:
    """Simbody's ``Function::Step`` (x0 < x1): y0 for x <= x0, y1 for x >= x1, between them
    y0 + (y1 - y0) s(u), u = (x - x0)/(x1 - x0), s(u) = u^3 (10 + u (6 u - 15)) (zero first
    and second derivatives at both ends), casadi."""
    u = (x - x0) * (1.0 / (x1 - x0))
    inside = y0 + (u * u * u * (10.0 + u * (6.0 * u - 15.0))) * (y1 - y0)
    return ca.if_else(x <= x0, y0, ca.if_else(x >= x1, y1, inside))


@dataclass(frozen=True)
class CoordinateLimitForce:
    """OpenSim's ``CoordinateLimitForce``: a spring and damper that act on one coordinate
    past its limits (module doc). The properties are the file's, in its units: for a
    rotational coordinate (OpenSim's motion type) the limits and the ``transition`` in
    degrees, the stiffnesses in N m/deg and the ``damping`` in N m s/deg; for a
    translational or coupled one in m, N/m and N s/m. ``motion_type`` is OpenSim's
    ("rotational", "translational" or "coupled"), ``line`` the element's line."""

    name: str
    coordinate: str
    upper_stiffness: float = 1.0
    upper_limit: float = 0.0
    lower_stiffness: float = 1.0
    lower_limit: float = 0.0
    damping: float = 0.001
    transition: float = 0.1
    compute_dissipation_energy: bool = False
    applies_force: bool = True
    motion_type: str = "rotational"
    line: int | None = None

    @property
    def scale(self) -> float:
        """w: pi/180 for a rotational coordinate (OpenSim's degrees), else 1."""
        return math.pi / 180.0 if self.motion_type == "rotational" else 1.0

    def force(self, q, qdot) -> tuple[Any, Any]:
        """(f, P_d) at the coordinate's value q and speed qdot (casadi; numbers give DM): the
        generalised force f and the power the damping dissipates P_d = -qdot f_damp >= 0
        (OpenSim's ``calcLimitForce`` and ``getPowerDissipation``; module doc)."""
        w = self.scale
        q_up, q_low = w * self.upper_limit, w * self.lower_limit
        k_up, k_low = self.upper_stiffness / w, self.lower_stiffness / w
        damp = self.damping / w
        K_up = _step(0.0, k_up, q_up, q_up + w * self.transition, q)
        K_low = _step(k_low, 0.0, q_low - w * self.transition, q_low, q)
        f_damp = -damp * (K_up / k_up + K_low / k_low) * qdot
        return -K_up * (q - q_up) + K_low * (q_low - q) + f_damp, -qdot * f_damp


#: the ForceSet classes OsimSystem models (module doc); any other force is refused by name
MODELLED_FORCES = ("Millard2012EquilibriumMuscle", "Thelen2003Muscle",
                   "DeGrooteFregly2016Muscle", "SmoothSphereHalfSpaceForce",
                   "CoordinateActuator", "HuntCrossleyForce", "CoordinateLimitForce")
#: a CoordinateLimitForce's properties with OpenSim 4.6's defaults (its constructProperties)
LIMIT_FORCE_PROPERTIES = {"upper_stiffness": 1.0, "upper_limit": 0.0, "lower_stiffness": 1.0,
                          "lower_limit": 0.0, "damping": 0.001, "transition": 0.1}
#: the child elements a CoordinateLimitForce may have
LIMIT_FORCE_PARTS = ("coordinate", *LIMIT_FORCE_PROPERTIES, "compute_dissipation_energy",
                     "appliesForce")


def _file_forces(path: Path, skeleton) -> tuple[list[CoordinateActuator],
                                                list[CoordinateLimitForce]]:
    """The file's CoordinateActuators and CoordinateLimitForces; one ModelFileError naming
    every other force of its ForceSet that OsimSystem would otherwise leave out silently
    (ExpressionBasedCoordinateForce, PointActuator, ...), with its line, in file order."""
    from .osim_skeleton import _Reader
    from .osim_xml import _objects, _text

    r = _Reader(path)
    actuators, limits, unread = [], [], []
    for fs in r.model.findall("ForceSet"):
        for force in _objects(r, fs):
            if force.tag not in MODELLED_FORCES:
                unread.append(force)
            elif force.tag == "CoordinateLimitForce":
                limits.append(_limit_force(r, force, skeleton))
            elif force.tag == "CoordinateActuator" and r.flag(force, "appliesForce", True):
                coordinate = (_text(force, "coordinate") or "").strip()

                def limit(tag: str, default: float, force=force) -> float:
                    text = (_text(force, tag) or "").strip()
                    try:  # OpenSim writes the unbounded defaults as -Inf / Inf
                        return float(text) if text else default
                    except ValueError:
                        raise r.error(force, f"<{tag}> = '{text}' is not a number",
                                      valid="a number, -Inf or Inf") from None
                actuators.append(CoordinateActuator(
                    coordinate, r.num(force, "optimal_force", 1.0),
                    limit("min_control", -math.inf), limit("max_control", math.inf)))
    if unread:
        rows = "\n  ".join(f"line {f.sourceline}: <{f.tag} name='{f.get('name')}'> "
                           f"({r.where(f)})" for f in unread)
        raise r.error(unread[0], f"{len(unread)} force(s) that OsimSystem does not model "
                      f"(they would be left out of the dynamics):\n  {rows}\n",
                      valid=", ".join(MODELLED_FORCES))
    return actuators, limits


def _motion_type(r, skeleton, coordinate: str) -> str:
    """OpenSim's motion type of a coordinate: for a CustomJoint, from the TransformAxes that
    name it (in the order rotation1..3, translation1..3): the last one whose function is a
    LinearFunction of slope +-1 makes it rotational (a rotation axis) or translational; a
    coordinate only in other functions is coupled (OpenSim's
    ``CustomJoint::constructCoordinates``). Other joints: their axes' kind."""
    from ..multibody.coupling import LinearFunction
    from .osim_skeleton import AXIS_NAMES, _names
    from .osim_xml import _elements, _text

    oc = skeleton.coordinates[coordinate]
    if oc.joint_type != "CustomJoint":
        return oc.kind
    joint = r.paths.get(f"/jointset/{oc.joint}")
    st = None if joint is None else joint.find("SpatialTransform")
    if st is None:
        return oc.kind
    axes = {ta.get("name"): ta for ta in _elements(st) if ta.tag == "TransformAxis"}
    kind = None
    for name in AXIS_NAMES:
        ta = axes.get(name)
        if ta is None or coordinate not in _names(_text(ta, "coordinates")):
            continue
        fn = r.function_child(ta, f"TransformAxis '{name}'")  # none: the identity
        if fn is None or (isinstance(fn, LinearFunction) and abs(fn.slope) == 1.0):
            kind = "rotational" if name.startswith("rotation") else "translational"
        elif kind is None:
            kind = "coupled"
    return kind or oc.kind


def _limit_force(r, el, skeleton) -> CoordinateLimitForce:
    """One CoordinateLimitForce element, every property checked (a ModelFileError names the
    element or property, its line and what is valid)."""
    from .osim_xml import _elements, _text

    name = el.get("name") or "CoordinateLimitForce"
    for sub in _elements(el):
        if sub.tag not in LIMIT_FORCE_PARTS:
            raise r.error(sub, f"CoordinateLimitForce '{name}': property <{sub.tag}> is not "
                          "one of OpenSim 4.6's", valid=", ".join(LIMIT_FORCE_PARTS))
    coordinate = (_text(el, "coordinate") or "").strip()
    coords = list(skeleton.coordinates)
    if coordinate not in coords:
        at = el.find("coordinate")
        raise r.error(el if at is None else at, f"CoordinateLimitForce '{name}': coordinate "
                      f"'{coordinate}' is not a coordinate of the model "
                      f"({closest(coordinate, coords) if coordinate else 'none given'})",
                      valid=", ".join(coords))
    for triple in skeleton.angular_velocity_coordinates:
        if coordinate in triple:
            raise r.error(el, f"CoordinateLimitForce '{name}' on '{coordinate}', a rotation "
                          "of a BallJoint or FreeJoint (whose OpenSim speed is an angular "
                          "velocity component, not the coordinate's rate)",
                          valid="a coordinate of any other joint")
    values = {k: r.num(el, k, d) for k, d in LIMIT_FORCE_PROPERTIES.items()}
    for key in ("upper_stiffness", "lower_stiffness", "transition"):
        if not values[key] > 0.0:
            why = ("OpenSim divides the damping's switch by it (0 gives NaN)"
                   if key.endswith("stiffness") else
                   "Simbody refuses a zero-length switch; a negative one reverses it")
            raise r.error(el.find(key) if el.find(key) is not None else el,
                          f"CoordinateLimitForce '{name}': <{key}> = {values[key]:g} ({why})",
                          valid="a number > 0")
    if values["damping"] < 0.0:
        raise r.error(el.find("damping"), f"CoordinateLimitForce '{name}': <damping> = "
                      f"{values['damping']:g} would feed energy in", valid="a number >= 0")
    if values["lower_limit"] > values["upper_limit"]:
        at = el.find("lower_limit")
        raise r.error(el if at is None else at, f"CoordinateLimitForce '{name}': lower_limit "
                      f"{values['lower_limit']:g} is above upper_limit "
                      f"{values['upper_limit']:g}", valid="lower_limit <= upper_limit")
    return CoordinateLimitForce(
        name, coordinate, **values,
        compute_dissipation_energy=r.flag(el, "compute_dissipation_energy", False),
        applies_force=r.flag(el, "appliesForce", True),
        motion_type=_motion_type(r, skeleton, coordinate), line=el.sourceline)


__all__ = ["LIMIT_FORCE_PARTS", "LIMIT_FORCE_PROPERTIES", "MODELLED_FORCES",
           "CoordinateActuator", "CoordinateLimitForce"]
