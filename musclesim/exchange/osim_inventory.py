"""Every component of an OpenSim model file the importer does not read, in file order.

:func:`unread_components` walks the whole ``<Model>`` once, before any of it is converted, and
returns one :class:`Unread` per component (an element listed in a set's ``<objects>``, in a
``<components>``, ``<frames>``, ``<coordinates>`` or ``<attached_geometry>`` list, or a set at
the top of the model) whose class is outside the subset :mod:`.osim_import` reads. The importer
raises one :class:`~musclesim.errors.ModelFileError` naming all of them, so a user sees the
whole gap at once rather than one element per attempt. It goes on inside an unread component
(a ``Millard2012EquilibriumMuscle``'s ``ConditionalPathPoint`` is listed too): each is work a
converter would have to do.

What is checked here is the *class* of a component. Properties of a read class that musclesim
cannot represent (a locked coordinate, fibre damping, a heel law of another form, a joint axis
out of the plane) are the importer's own, later checks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

#: classes whose instances the importer reads (display geometry is read or skipped with a note)
READ = {"Ground", "Body", "PhysicalOffsetFrame", "PinJoint", "Coordinate",
        "DeGrooteFregly2016Muscle", "PathPoint", "ExpressionBasedCoordinateForce", "Marker",
        "Cylinder", "Sphere", "Brick", "Mesh", "Ellipsoid", "Cone", "Torus", "Arrow", "Line",
        "FrameGeometry", "LineGeometry", "ArrowGeometry"}
#: sets at the top of the model, and the kind of component each holds
TOP_SETS = {"BodySet": "a body", "JointSet": "a joint", "ForceSet": "a force",
            "MarkerSet": "a marker", "ControllerSet": "a controller",
            "ConstraintSet": "a constraint", "ContactGeometrySet": "contact geometry",
            "ProbeSet": "a probe", "ComponentSet": "an extra component"}
#: sets inside components, and the kind of component each holds
INNER_SETS = {"WrapObjectSet": "a wrapping surface", "PathWrapSet": "path wrapping",
              "PathPointSet": "a path point"}
LISTS = {"objects", "components", "frames", "coordinates", "attached_geometry"}
#: what osim_xml puts for OpenSim's "::" in a class-qualified tag
QUALIFIED = "__"


@dataclass(frozen=True)
class Unread:
    """One component the importer does not read."""

    line: int | None
    tag: str
    name: str | None
    path: str  # component path, as a socket names it
    kind: str  # what it is, in words (and why musclesim lacks it, where that is short)

    def describe(self) -> str:
        label = f"<{self.tag}" + (f" name='{self.name}'" if self.name else "") + ">"
        return f"line {self.line}: {label} at {self.path} ({self.kind})"


def _kind(el, holder: str | None) -> str:
    tag = el.tag
    if tag == "CustomJoint":
        used = sorted({f.tag for axis in el.iter("TransformAxis") for f in axis
                       if isinstance(f.tag, str) and f.tag[:1].isupper()} - {"Constant"})
        how = ", ".join(used) if used else "constant transforms only"
        return f"a joint whose SpatialTransform moves the child through {how}"
    if tag.endswith("Joint"):
        return "a joint type other than PinJoint"
    if tag.endswith("Muscle"):
        return "a muscle class other than DeGrooteFregly2016Muscle"
    if tag.startswith("Contact") or tag.endswith("ContactGeometry"):
        return "contact geometry"
    if tag in ("ConditionalPathPoint", "MovingPathPoint"):
        return "a path point that moves or switches with a coordinate"
    return holder or "a component"


def unread_components(model, where: Callable[[Any], str]) -> list[Unread]:
    """The components of the ``<Model>`` element ``model`` the importer does not read, in file
    order (module docstring); ``where(element)`` gives an element's component path."""
    out: list[Unread] = []

    def visit(el, holder: str | None) -> None:
        for c in el:
            if not isinstance(c.tag, str):
                continue
            if QUALIFIED in c.tag:
                # a class-qualified property list (<HuntCrossleyForce::ContactParametersSet>,
                # renamed <HuntCrossleyForce__...> by osim_xml): parameters of the component
                # that holds it (listed itself), not components of their own
                continue
            if c.tag in TOP_SETS or c.tag in INNER_SETS:
                visit(c, TOP_SETS.get(c.tag) or INNER_SETS[c.tag])
            elif c.tag in LISTS:
                for item in c:
                    if not isinstance(item.tag, str):
                        continue
                    if item.tag not in READ:
                        out.append(Unread(item.sourceline, item.tag, item.get("name"),
                                          where(item), _kind(item, holder)))
                    visit(item, None)
            else:
                visit(c, holder)

    visit(model, None)
    return sorted(out, key=lambda u: (u.line or 0))
