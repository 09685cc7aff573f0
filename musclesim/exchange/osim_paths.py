"""Muscle paths of an OpenSim 4 model file: every ``GeometryPath`` of its ForceSet (muscles and
other path actuators), read with lxml (no ``opensim`` import), and the musculotendon lengths
l(q) and moment arms r_j = -∂l/∂q_j on the skeleton of :mod:`musclesim.exchange.osim_skeleton`
in its independent coordinates.

What is read, per path, in the order of its ``PathPointSet``:

* ``PathPoint``: ``socket_parent_frame`` (a Body, Ground or PhysicalOffsetFrame) and
  ``location`` in that frame.
* ``ConditionalPathPoint``: the same, active when its ``socket_coordinate``'s value q satisfies
  r0 - 1e-5 <= q <= r1 + 1e-5 (``range`` = r0 r1; OpenSim's ``isActive``, tolerance included).
* ``MovingPathPoint``: ``x_location``/``y_location``/``z_location`` (in the parent frame), each a
  function (``SimmSpline``, ``LinearFunction``, ``Constant``, ``PolynomialFunction``,
  ``MultiplierFunction``: osim_skeleton's readers) of its ``socket_x/y/z_coordinate``'s value
  clamped to that coordinate's range, as OpenSim's ``getLocation`` clamps it (a component with
  no coordinate is its function at 0). OpenSim requires one coordinate for all three; here they
  may differ.

The path is the polyline through the active points: l = Σ |p_{k+1} - p_k| (OpenSim's
``GeometryPath::getLength`` without wrapping). With e_k the unit vector of segment k and J_k =
∂p_k/∂q_i the point's Jacobian in the independent coordinates (the point Jacobian of its body
times the coupling Jacobian G, plus, for a moving point, R_GF ∂loc/∂q_c G[c] for the coordinate
c of each moving component, coupled coordinates through the chain rule),

    ∂l/∂q_i = Σ_k e_kᵀ (J_{k+1} - J_k),    r = -∂l/∂q_i.

What OpenSim's ``computeMomentArm(state, coordinate)`` is (its MomentArmSolver): Cᵀ f, with f
the mobility forces of a unit tension along the path (every coordinate a mobility, moving
points' ``getdPointdQ`` terms included: f = -∂l/∂q in the mobilities,
:meth:`OsimPaths.mobility_moment_arms`) and C the speeds after setting the coordinate's speed
to 1, the others to 0, and projecting onto the velocity constraints, divided by the
coordinate's own speed after the projection. For an independent coordinate C is the column of
∂u/∂v_i, so Cᵀ f = -∂l/∂q_i, this module's r. For the dependent coordinate d = f(c) of a
coupler, C is that column of c divided by f'(c): OpenSim's moment arm about d is r_c / f'(c)
(in leg6dof9musc knee_angle_pat_r = knee_angle_r, so OpenSim's moment arm about the patella's
coordinate is the knee's). :meth:`OsimPaths.opensim_moment_arms` gives these. Clamping does
not enter OpenSim's derivative (``getdPointdQ`` is unclamped): outside a coordinate's range
OpenSim's moment arm is not the derivative of its length; inside, both agree.

Not supported (:class:`~musclesim.errors.ModelFileError` naming the element and its line):
wrapping (a ``PathWrap`` in a path's ``PathWrapSet``), other point classes, other path classes
(``FunctionBasedPath``, ...). Wrap objects on bodies without a PathWrap using them are noted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ModelFileError
from ..multibody.coupling import Constant, CoupledMultibody
from .osim_skeleton import OsimSkeleton, _Reader, read_osim_skeleton
from .osim_xml import _elements, _objects, _text

POINT_TYPES = ("PathPoint", "ConditionalPathPoint", "MovingPathPoint")
"""The path point classes read."""
CONDITIONAL_TOLERANCE = 1e-5
"""OpenSim's slack on a ConditionalPathPoint's range (``isActive``)."""
PATH_PARTS = {"PathPointSet", "PathWrapSet", "Appearance", "default_color", "components"}
POINT_PARTS = {
    "PathPoint": {"socket_parent_frame", "location", "components"},
    "ConditionalPathPoint": {"socket_parent_frame", "location", "socket_coordinate", "range",
                             "components"},
    "MovingPathPoint": {"socket_parent_frame", "location", "socket_x_coordinate",
                        "socket_y_coordinate", "socket_z_coordinate", "x_location",
                        "y_location", "z_location", "components"},
}


@dataclass(frozen=True)
class OsimPathPoint:
    """One point of a path. ``location`` is in the parent frame F (a fixed point's; a moving
    point's functions are ``functions``, of ``coordinates``); (R_BF, p_BF) place F on
    ``body``; ``frame`` is the body's pin frame (``None`` for ground)."""

    name: str
    kind: str  # "PathPoint", "ConditionalPathPoint", "MovingPathPoint"
    body: str
    frame: str | None
    R_BF: np.ndarray
    p_BF: np.ndarray
    location: np.ndarray
    #: conditional point: (coordinate, r0, r1)
    condition: tuple[str, float, float] | None = None
    #: moving point: the x, y, z functions and their coordinates (None: evaluated at 0)
    functions: tuple[Any, Any, Any] | None = None
    coordinates: tuple[str | None, str | None, str | None] | None = None
    line: int | None = None


@dataclass(frozen=True)
class OsimPath:
    """The GeometryPath of one force (a muscle or another path actuator)."""

    name: str
    force_type: str
    points: tuple[OsimPathPoint, ...]
    line: int | None


@dataclass
class _ActivePoints:
    """One path's active points (:meth:`OsimPaths._active`)."""

    indices: list[int]
    names: list[str]
    points: list[np.ndarray]
    jacobians: list[np.ndarray | None]


@dataclass
class OsimPaths:
    """Every path of a model on its skeleton (module doc). ``q_i`` are the skeleton's
    independent coordinates (:attr:`OsimSkeleton.coordinate_names`, :meth:`OsimSkeleton.coupled`);
    lengths in m, moment arms in m (rotational coordinates) or dimensionless (translational)."""

    skeleton: OsimSkeleton
    paths: list[OsimPath]
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.paths]

    def path(self, name: str) -> OsimPath:
        for p in self.paths:
            if p.name == name:
                return p
        raise KeyError(f"no path named '{name}'; valid: {', '.join(self.names)}")

    # --- coordinates ------------------------------------------------------------------------------

    def _coordinate_rows(self) -> dict[str, tuple[int, int]]:
        model = self.skeleton.model
        out = {}
        for c, joint in self.skeleton.joint_of_coordinate.items():
            j = model.joints[model.getJointId(joint)]
            out[c] = (int(j.idx_q), int(j.idx_v))
        return out

    # --- numpy ------------------------------------------------------------------------------------

    def _active(self, cm: CoupledMultibody, x, which: list[OsimPath] | None = None, *,
                jacobians: bool = True) -> list[_ActivePoints]:
        """Each path's active points at cm's coordinates x: their index in the path, name,
        world position and (``jacobians``) 3 × nv Jacobian in cm's coordinates. The one loop
        over the points that lengths, moment arms and drawn positions share."""
        x = np.asarray(x, float)
        mb = cm.multibody
        q = np.asarray(cm.configuration(x), float)
        G = np.asarray(cm.coupling_jacobian(x), float) if jacobians else None
        rows = self._coordinate_rows()
        placements: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        jac_cache: dict[tuple[str, bytes], np.ndarray] = {}
        out: list[_ActivePoints] = []
        for path in self.paths if which is None else which:
            act = _ActivePoints([], [], [], [])
            for i, pt in enumerate(path.points):
                if pt.condition is not None:
                    c, lo, hi = pt.condition
                    v = q[rows[c][0]]
                    if not (lo - CONDITIONAL_TOLERANCE <= v <= hi + CONDITIONAL_TOLERANCE):
                        continue
                loc = pt.location
                dloc = np.zeros((3, cm.nv))
                if pt.functions is not None:
                    loc = np.zeros(3)
                    for k in range(3):
                        c = pt.coordinates[k]
                        if c is None:
                            loc[k] = float(pt.functions[k].evaluate(0.0)[0])
                            continue
                        lo, hi = self.skeleton.coordinates[c].range
                        v = q[rows[c][0]]
                        f, d1, _ = pt.functions[k].evaluate(float(np.clip(v, lo, hi)))
                        loc[k] = float(f)
                        if G is not None and lo <= v <= hi:
                            dloc[k] = float(d1) * G[rows[c][1]]
                local = pt.R_BF @ loc + pt.p_BF
                J = None
                if pt.frame is None:
                    R, t = np.eye(3), np.zeros(3)
                    if G is not None:
                        J = np.zeros((3, cm.nv))
                else:
                    if pt.frame not in placements:
                        Rf, tf = mb.frame_placement(q, pt.frame)
                        placements[pt.frame] = (np.asarray(Rf, float), np.asarray(tf, float))
                    R, t = placements[pt.frame]
                    if G is not None:
                        key = (pt.frame, local.tobytes())
                        if key not in jac_cache:
                            jac_cache[key] = np.asarray(mb.point_jacobian(q, pt.frame, local),
                                                        float) @ G
                        J = jac_cache[key]
                if J is not None and pt.functions is not None:
                    J = J + R @ pt.R_BF @ dloc
                act.indices.append(i)
                act.names.append(pt.name)
                act.points.append(R @ local + t)
                act.jacobians.append(J)
            out.append(act)
        return out

    def _evaluate(self, cm: CoupledMultibody, x, which: list[OsimPath] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, list[list[str]]]:
        """(lengths, ∂l/∂x, active point names) at cm's coordinates x."""
        active = self._active(cm, x, which)
        lengths = np.zeros(len(active))
        grads = np.zeros((len(active), cm.nv))
        for m, act in enumerate(active):
            pts, jacs = act.points, act.jacobians
            for k in range(len(pts) - 1):
                d = pts[k + 1] - pts[k]
                n = float(np.linalg.norm(d))
                lengths[m] += n
                if n > 0.0:
                    grads[m] += (d / n) @ (jacs[k + 1] - jacs[k])
        return lengths, grads, [act.names for act in active]

    def point_positions(self, q_i, *, all_points: bool = False) -> list[np.ndarray]:
        """World positions (k, 3) of each path's points at the independent coordinates q_i
        (in :attr:`names` order; the skeleton's world, m): the active points (the polyline
        whose length :meth:`lengths` gives). With ``all_points`` every point of the path, in
        path order, so k is fixed per path (for drawing a motion): an inactive
        ConditionalPathPoint sits on the active point before it (after it if none is before),
        which leaves the polyline and its length unchanged."""
        active = self._active(self.skeleton.coupled(), q_i, jacobians=False)
        out = []
        for path, act in zip(self.paths, active, strict=True):
            pts = np.array(act.points, float).reshape(-1, 3)
            if all_points and len(act.indices) < len(path.points):
                if not act.indices:
                    raise ValueError(f"path '{path.name}' has no active point at q_i")
                # each point takes the last active point at or before it (the first after it
                # for the points before the first active one)
                take = np.searchsorted(act.indices, np.arange(len(path.points)), side="right")
                pts = pts[np.maximum(take - 1, 0)]
            out.append(pts)
        return out

    def lengths(self, q_i) -> np.ndarray:
        """Every path's length at the independent coordinates q_i (in :attr:`names` order)."""
        return self._evaluate(self.skeleton.coupled(), q_i)[0]

    def moment_arms(self, q_i) -> np.ndarray:
        """r = -∂l/∂q_i: one row per path, one column per independent coordinate."""
        return -self._evaluate(self.skeleton.coupled(), q_i)[1]

    def lengths_and_moment_arms(self, q_i) -> tuple[np.ndarray, np.ndarray]:
        lengths, grads, _ = self._evaluate(self.skeleton.coupled(), q_i)
        return lengths, -grads

    def active_points(self, q_i) -> dict[str, list[str]]:
        """The names of each path's active points at q_i (OpenSim's current path, no wrap)."""
        names = self._evaluate(self.skeleton.coupled(), q_i)[2]
        return dict(zip(self.names, names, strict=True))

    def mobility_moment_arms(self, q) -> np.ndarray:
        """-∂l/∂q with every coordinate independent (q and the columns in
        :attr:`OsimSkeleton.mobility_names` order, :meth:`OsimSkeleton.tree`): the mobility
        forces of a unit tension, OpenSim's f in Cᵀ f (module doc). Meaningful at q
        satisfying the model's couplers and locks."""
        return -self._evaluate(self.skeleton.tree(), q)[1]

    def opensim_moment_arms(self, q_i) -> dict[str, np.ndarray]:
        """What OpenSim's ``computeMomentArm`` gives about every coordinate (by name, one entry
        per path): the independent coordinates' r; a coupler's dependent coordinate d = f(c),
        r_c / f'(c); a locked coordinate (unlocked by the solver), its mobility force."""
        sk = self.skeleton
        r = self.moment_arms(q_i)
        out = {c: r[:, k] for k, c in enumerate(sk.coordinate_names)}
        q, _ = sk.mobility_state(q_i)
        f = self.mobility_moment_arms(q)
        values = dict(zip(sk.mobility_names, q, strict=True))
        for k, c in enumerate(sk.mobility_names):
            if c in out:
                continue
            if c in sk.coupled_coordinates and not sk.coordinates[c].locked:
                ind, fn = sk.coupled_coordinates[c]
                root = ind
                slope = float(fn.evaluate(values[ind])[1])
                while root in sk.coupled_coordinates:  # chained couplers
                    nxt, g = sk.coupled_coordinates[root]
                    slope *= float(g.evaluate(values[nxt])[1])
                    root = nxt
                if root in out and slope != 0.0:
                    out[c] = out[root] / slope
                    continue
            out[c] = f[:, k]
        return out

    # --- casadi -----------------------------------------------------------------------------------

    def casadi_lengths(self, q_i):
        """The lengths as a casadi expression of q_i (``SX``/``MX``): conditional points by
        ``if_else`` on their coordinate, moving points' coordinates clamped by fmin/fmax."""
        cm = self.skeleton.coupled()
        mb = cm.multibody
        q = cm.configuration(q_i)
        rows = self._coordinate_rows()
        frames = mb.frame_names
        placements = mb.frame_placements(q)
        out = []
        for path in self.paths:
            total = 0.0
            prev = None  # position of the last active point (an expression), or None
            has_prev: Any = False
            for pt in path.points:
                if pt.functions is not None:
                    comps = []
                    for k in range(3):
                        c = pt.coordinates[k]
                        if c is None:
                            comps.append(float(pt.functions[k].evaluate(0.0)[0]))
                            continue
                        lo, hi = self.skeleton.coordinates[c].range
                        v = ca.fmin(ca.fmax(q[rows[c][0]], lo), hi)
                        comps.append(pt.functions[k].evaluate(v)[0])
                    loc = ca.vertcat(*comps)
                else:
                    loc = ca.DM(pt.location)
                local = ca.DM(pt.R_BF) @ loc + ca.DM(pt.p_BF)
                if pt.frame is None:
                    p = local
                else:
                    R, t = placements[frames.index(pt.frame)]
                    p = R @ local + t
                active: Any = True
                if pt.condition is not None:
                    c, lo, hi = pt.condition
                    v = q[rows[c][0]]
                    active = ca.logic_and(v >= lo - CONDITIONAL_TOLERANCE,
                                          v <= hi + CONDITIONAL_TOLERANCE)
                if prev is not None:
                    seg = ca.norm_2(p - prev)
                    if active is True and has_prev is True:
                        total = total + seg
                    else:
                        total = total + ca.if_else(ca.logic_and(active, has_prev), seg, 0.0)
                if active is True:
                    prev, has_prev = p, True
                elif prev is None:
                    prev, has_prev = p, active
                else:
                    prev = ca.if_else(active, p, prev)
                    has_prev = True if has_prev is True else ca.logic_or(active, has_prev)
            out.append(total)
        return ca.vertcat(*out)

    def casadi_function(self, *, cse: bool = True) -> ca.Function:
        """casadi Function q_i -> (lengths, moment_arms) (n_paths, n_paths × nv) on ``SX``."""
        nq = self.skeleton.coupled().nq
        x = ca.SX.sym("q_i", nq)
        lengths = self.casadi_lengths(x)
        arms = -ca.jacobian(lengths, x)
        return ca.Function("osim_paths", [x], [lengths, arms], ["q_i"],
                           ["lengths", "moment_arms"], {"cse": cse})


# --- reading --------------------------------------------------------------------------------------


def _unsupported(r: _Reader, el, what: str, valid: str) -> ModelFileError:
    name = el.get("name")
    label = f"<{el.tag}" + (f" name='{name}'" if name else "") + ">"
    return r.error(el, f"{label} {what} is not supported by musclesim's OpenSim path reader",
                   valid=valid)


def _frame(r: _Reader, sk: OsimSkeleton, el) -> tuple[str, str | None, np.ndarray, np.ndarray]:
    parent = r.resolve(el, _text(el, "socket_parent_frame"), "socket_parent_frame")
    body, X = r.frame_pose(parent)
    if body == "ground":
        frame = None
    elif body in sk.body_frames:
        frame = sk.body_frames[body]
    else:
        raise r.error(el, f"path point '{el.get('name')}' is on body '{body}', which the "
                      "skeleton does not have", valid=", ".join(sk.body_frames))
    return body, frame, np.asarray(X.rotation, float), np.asarray(X.translation, float)


def _coordinate(r: _Reader, sk: OsimSkeleton, el, socket: str) -> str:
    target = r.resolve(el, _text(el, socket), socket)
    name = target.get("name")
    if target.tag != "Coordinate" or name not in sk.coordinates:
        raise r.error(el, f"{socket} = '{_text(el, socket)}' is not a coordinate of the "
                      "model", valid=", ".join(sk.coordinates))
    return name


def _point(r: _Reader, sk: OsimSkeleton, el, owner: str) -> OsimPathPoint:
    if el.tag not in POINT_TYPES:
        raise _unsupported(r, el, f"in the path of '{owner}'", ", ".join(POINT_TYPES))
    name = el.get("name") or "?"
    for c in _elements(el):
        if c.tag not in POINT_PARTS[el.tag]:
            raise _unsupported(r, c, f"inside {el.tag} '{name}'",
                               ", ".join(sorted(POINT_PARTS[el.tag])))
    body, frame, R, p = _frame(r, sk, el)
    if el.tag == "MovingPathPoint":
        functions, coords = [], []
        for axis in "xyz":
            fel = el.find(f"{axis}_location")
            f = None if fel is None else r.function_child(fel, f"{axis}_location")
            functions.append(Constant(0.0) if f is None else f)
            text = _text(el, f"socket_{axis}_coordinate")
            coords.append(_coordinate(r, sk, el, f"socket_{axis}_coordinate") if text else None)
        return OsimPathPoint(name, el.tag, body, frame, R, p, np.zeros(3),
                             functions=tuple(functions), coordinates=tuple(coords),
                             line=el.sourceline)
    location = r.vec(el, "location", 3, (0.0, 0.0, 0.0))
    condition = None
    if el.tag == "ConditionalPathPoint":
        c = _coordinate(r, sk, el, "socket_coordinate")
        lo, hi = r.vec(el, "range", 2, (-0.1, 0.1))
        if lo > hi:
            raise r.error(el, f"ConditionalPathPoint '{name}' has range {lo:g} > {hi:g}",
                          valid="r0 <= r1")
        condition = (c, float(lo), float(hi))
    return OsimPathPoint(name, el.tag, body, frame, R, p, np.asarray(location, float),
                         condition=condition, line=el.sourceline)


def _path(r: _Reader, sk: OsimSkeleton, force, gp) -> OsimPath:
    name = force.get("name") or "?"
    for c in _elements(gp):
        if c.tag not in PATH_PARTS:
            raise _unsupported(r, c, f"inside the GeometryPath of '{name}'",
                               ", ".join(sorted(PATH_PARTS)))
    wraps = gp.find("PathWrapSet")
    if wraps is not None:
        for w in _objects(r, wraps):
            raise _unsupported(r, w, f"(wrapping of the path of '{name}' over "
                                f"'{_text(w, 'wrap_object') or '?'}')",
                                "paths of PathPoint, ConditionalPathPoint, MovingPathPoint "
                                "without wrapping")
    pps = gp.find("PathPointSet")
    points = [] if pps is None else [_point(r, sk, el, name) for el in _objects(r, pps)]
    if len(points) < 2:
        raise r.error(gp, f"the path of '{name}' has {len(points)} points",
                      valid="at least two path points")
    return OsimPath(name, force.tag, tuple(points), force.sourceline)


def read_osim_paths(path: str | Path, skeleton: OsimSkeleton | None = None) -> OsimPaths:
    """Every GeometryPath of the ForceSet of the OpenSim 4 model file ``path`` (module doc), on
    ``skeleton`` (read from the same file when not given)."""
    file = Path(path)
    sk = read_osim_skeleton(file) if skeleton is None else skeleton
    r = _Reader(file)
    paths: list[OsimPath] = []
    notes: list[str] = []
    for fs in r.model.findall("ForceSet"):
        for force in _objects(r, fs):
            gps = [c for c in _elements(force) if c.tag == "GeometryPath"]
            others = [c for c in _elements(force) if c.tag.endswith("Path")
                      and c.tag != "GeometryPath"]
            if others:
                raise _unsupported(r, others[0], f"(the path of '{force.get('name')}')",
                                    "GeometryPath")
            if not gps:
                continue
            if len(gps) > 1:
                raise r.error(force, f"'{force.get('name')}' has {len(gps)} GeometryPaths",
                              valid="one")
            paths.append(_path(r, sk, force, gps[0]))
    names = [p.name for p in paths]
    if len(set(names)) != len(names):
        raise r.error(r.model, "two forces with a path share a name",
                      valid="unique force names")
    wrap_objects = sum(len(_objects(r, w)) for w in r.model.iter("WrapObjectSet"))
    if wrap_objects:
        notes.append(f"{wrap_objects} wrap objects on bodies, used by no path: ignored")
    return OsimPaths(sk, paths, notes)


__all__ = ["CONDITIONAL_TOLERANCE", "POINT_TYPES", "OsimPath", "OsimPathPoint", "OsimPaths",
           "read_osim_paths"]
