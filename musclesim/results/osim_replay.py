"""Replay a motion of an OpenSim model (its skeleton, muscle paths and contact spheres as the
readers of :mod:`musclesim.exchange` give them) with the scene machinery of
:mod:`musclesim.results.replay`: this module only produces the
:class:`~musclesim.results.scene.Scene`.

Inputs: ``skeleton = read_osim_skeleton(file)``, ``paths = read_osim_paths(file, skeleton)``,
``contacts`` (:class:`~musclesim.exchange.SphereContact`, e.g. ``read_osim_contacts(file)``) and
a :class:`~musclesim.trajectory.Trajectory` with the states ``q/<coordinate>`` (and, with
contacts, ``qdot/<coordinate>``) of every independent coordinate
(:attr:`OsimSkeleton.coordinate_names`) and, optionally, ``activation/<muscle>`` (a muscle
without one is drawn grey).

Axes. OpenSim's world is y up (gravity −y), x forward, z to the subject's right; meshcat's is
z up. Points map as (x, y, z)_OpenSim → (x, −z, y)_meshcat (:data:`OSIM_TO_MESHCAT`, a rotation
of +90° about x), so the sagittal camera on −y sees the subject's right side, +x to the right
of the screen. A body's placement (R, p) maps to (A R, A p): its shapes stay in the body's own
(OpenSim) axes.

Drawing choices (the .vtp display meshes the models name are not shipped, so every body is
simple geometry, made from the model's own numbers, :func:`osim_visuals`):

* each body: a bone (a cylinder of :data:`BONE_RADIUS`) from its origin to each child joint's
  origin at the default pose (femur hip → knee, tibia knee → ankle), with a joint sphere there
  (where a joint also translates, as gait10dof18musc's knee does by up to 2.7 cm over its
  range, the child's origin moves off the bone's end by that much); a segment within
  :data:`PLATE_SLOPE_DEG` of level at the default pose is a plate instead
  (:data:`PLATE_SIZE`: the foot from calcn to toes); a body without children
  gets the segment from its origin to twice its centre of mass (a uniform rod's far end):
  the toes a plate; one pointing up (within 30° of vertical) is a trunk, a thicker cylinder to
  80 % of it with a head sphere at its end;
* bodies on the subject's left (origin z < −2 cm at the default pose) are drawn darker, so the
  two legs tell apart in the side view; contact spheres are spheres of their radius;
* muscles through their path points at their true positions (no offset toward the camera:
  the right leg is the near one), radius ∝ √F0 with ``muscles`` (an
  :class:`~musclesim.exchange.OsimMuscles`), else uniform; an inactive ConditionalPathPoint sits
  on its active neighbour (:meth:`OsimPaths.point_positions` ``all_points``), so the drawn chain
  is OpenSim's current path;
* one ground-reaction arrow per foot: the sum of the forces of that foot's spheres, drawn at
  their centre of pressure (the contact points weighted by their normal force). Per sphere,
  four to six arrows at a few centimetres from each other would hide one another and the foot;
  the foot's resultant is what a force plate under it measures. A foot is the spheres of one
  branch of the body tree below the root (a leg); its arrow is named ``grf_<body>`` after the
  deepest body common to its spheres (``grf_calcn_r``). Contacts that do not apply their force
  (``applies_force`` False) are left out;
* the ground is the contacts' plane when they share one level plane (else OpenSim's y = 0),
  long enough for the motion.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import meshcat.geometry as mg
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ModelFileError
from ..exchange.osim_contact import SphereContact, sphere_contact_forces
from ..exchange.osim_muscles import OsimMuscles
from ..exchange.osim_paths import OsimPaths
from ..exchange.osim_skeleton import OsimSkeleton, _Reader
from ..exchange.osim_xml import _objects, _text
from ..trajectory import Trajectory
from .replay import (
    GRF_RGB,
    Replay,
    _y_to,
    resample,
    scene_replay,
    write_replay_html,
)
from .scene import ForceArrow, MuscleStyle, Scene, Visual

log = logging.getLogger("musclesim.results.osim_replay")

OSIM_TO_MESHCAT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(x, y, z)_OpenSim → (x, −z, y)_meshcat."""

# --- drawing constants (m, RGB 0..1) -------------------------------------------------------------
BONE_RADIUS = 0.018
JOINT_RADIUS = 0.026
PLATE_SLOPE_DEG = 20.0          # a segment this close to level at the default pose is a plate
PLATE_SIZE = (0.03, 0.08)       # thickness (up), width (across)
TRUNK_RADIUS = 0.07
HEAD_RADIUS = 0.1
MIN_SEGMENT = 0.01              # shorter segments are not drawn
MUSCLE_RADIUS = 0.010           # the strongest muscle's radius; others ∝ sqrt(F0)
MUSCLE_MIN_RADIUS = 0.004
DEFAULT_A_MIN = 0.01            # OpenSim's default minimum_activation (without ``muscles``)
BONE_RGBA = (0.80, 0.75, 0.65, 1.0)
LEFT_RGBA = (0.60, 0.56, 0.48, 1.0)
TRUNK_RGBA = (0.70, 0.72, 0.80, 1.0)
CONTACT_RGBA = (0.30, 0.30, 0.36, 1.0)
LEGEND = "force arrows (ground, one per foot, green)"


def to_meshcat(points) -> np.ndarray:
    """OpenSim world points (..., 3) in the meshcat world."""
    return np.asarray(points, float) @ OSIM_TO_MESHCAT.T


def _placement(R, p) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = OSIM_TO_MESHCAT @ np.asarray(R, float)
    M[:3, 3] = OSIM_TO_MESHCAT @ np.asarray(p, float).reshape(3)
    return M


# --- the body tree and its shapes ----------------------------------------------------------------
@dataclass(frozen=True)
class _Body:
    name: str
    parent: str | None                 # None: on ground
    child_frame: np.ndarray            # origin of its joint's child frame, in this body
    mass_center: np.ndarray


def _bodies(skeleton: OsimSkeleton) -> dict[str, _Body]:
    """The OpenSim body tree of ``skeleton`` (from its file: the pin model merges welded
    bodies onto one joint and so does not say which welded body is whose parent)."""
    r = _Reader(Path(skeleton.source))
    centres: dict[str, np.ndarray] = {}
    for bs in r.model.findall("BodySet"):
        for b in _objects(r, bs):
            centres[b.get("name")] = r.vec(b, "mass_center", 3, (0.0, 0.0, 0.0))
    tree: dict[str, tuple[str | None, np.ndarray]] = {}
    for js in r.model.findall("JointSet"):
        for j in _objects(r, js):
            parent = r.resolve(j, _text(j, "socket_parent_frame"), "socket_parent_frame")
            child = r.resolve(j, _text(j, "socket_child_frame"), "socket_child_frame")
            pbody, _ = r.frame_pose(parent)
            cbody, X_CF = r.frame_pose(child)
            tree[cbody] = (None if pbody == "ground" else pbody,
                           np.asarray(X_CF.translation, float))
    out = {}
    for name in skeleton.body_frames:
        parent, at = tree.get(name, (None, np.zeros(3)))
        out[name] = _Body(name, parent, at, np.asarray(centres.get(name, np.zeros(3)), float))
    return out


def _ancestors(bodies: dict[str, _Body], name: str) -> list[str]:
    """``name`` and its ancestors, up to the root (the body on ground)."""
    out = [name]
    while bodies[out[-1]].parent is not None and bodies[out[-1]].parent in bodies:
        out.append(bodies[out[-1]].parent)
    return out


def _cube(half) -> np.ndarray:
    h = np.broadcast_to(np.asarray(half, float), 3)
    return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1)
                     for sz in (-1, 1)])


def _sphere(link: str, name: str, centre, radius: float, rgba) -> Visual:
    M = np.eye(4)
    M[:3, 3] = centre
    return Visual(link, name, mg.Sphere(radius), rgba, M, np.asarray(centre) + _cube(radius))


def _cylinder(link: str, name: str, a, b, radius: float, rgba) -> Visual:
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    L = float(np.linalg.norm(d))
    M = np.eye(4)
    M[:3, :3] = Rotation.from_quat(_y_to((d / L)[None])[0]).as_matrix()
    M[:3, 3] = (a + b) / 2
    ext = np.concatenate([a + _cube(radius), b + _cube(radius)])
    return Visual(link, name, mg.Cylinder(L, radius), rgba, M, ext)


def _plate(link: str, name: str, a, b, rgba) -> Visual:
    """A box from a to b (body frame), PLATE_SIZE thick (along the body's y made normal to the
    segment) and wide (the third axis)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    x = (b - a) / np.linalg.norm(b - a)
    z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    z /= np.linalg.norm(z)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    M[:3, 3] = (a + b) / 2
    size = np.array([float(np.linalg.norm(b - a)), *PLATE_SIZE])
    ext = (M[:3, :3] @ _cube(size / 2).T).T + M[:3, 3]
    return Visual(link, name, mg.Box(size.tolist()), rgba, M, ext)


def osim_visuals(skeleton: OsimSkeleton, contacts: list[SphereContact] = ()) -> list[Visual]:
    """The shapes drawn for ``skeleton``'s bodies and ``contacts``' spheres, each in its body's
    frame (module doc: bones to the child joints, plates near level, a trunk and head, joint
    and contact spheres)."""
    bodies = _bodies(skeleton)
    cm = skeleton.coupled()
    q0 = np.array([skeleton.coordinates[c].default for c in skeleton.coordinate_names])
    R0 = {b: np.asarray(cm.frame_placement(q0, f)[0], float)
          for b, f in skeleton.body_frames.items()}
    p0 = {b: np.asarray(cm.frame_placement(q0, f)[1], float).reshape(3)
          for b, f in skeleton.body_frames.items()}
    children: dict[str, list[_Body]] = {b: [] for b in bodies}
    for b in bodies.values():
        if b.parent in children:
            children[b.parent].append(b)

    def joint_in(name: str, child: _Body) -> np.ndarray:  # at the default pose, in ``name``
        return R0[name].T @ (p0[child.name] + R0[child.name] @ child.child_frame - p0[name])

    out: list[Visual] = []
    for name, body in bodies.items():
        rgba = LEFT_RGBA if p0[name][2] < -0.02 else BONE_RGBA
        ends = [(f"bone_{c.name}", joint_in(name, c)) for c in children[name]]
        leaf = not ends
        if leaf:
            ends = [("segment", 2.0 * body.mass_center)]
        for label, end in ends:
            L = float(np.linalg.norm(end))
            if L < MIN_SEGMENT:
                continue
            up = float((R0[name] @ end)[1]) / L          # OpenSim y is up
            if abs(up) < np.sin(np.radians(PLATE_SLOPE_DEG)):
                out.append(_plate(name, label, np.zeros(3), end, rgba))
            elif leaf and up > np.cos(np.radians(30.0)):  # a trunk with its head
                out.append(_cylinder(name, "trunk", np.zeros(3), 0.8 * end, TRUNK_RADIUS,
                                     TRUNK_RGBA))
                out.append(_sphere(name, "head", end, HEAD_RADIUS, TRUNK_RGBA))
            else:
                out.append(_cylinder(name, label, np.zeros(3), end, BONE_RADIUS, rgba))
            if not leaf:
                out.append(_sphere(name, f"joint_{label[5:]}", end, JOINT_RADIUS, rgba))
    for c in contacts:
        out.append(_sphere(c.sphere.frame, f"contact_{c.name}", c.sphere.location,
                           c.sphere.radius, CONTACT_RGBA))
    return out


def _feet(bodies: dict[str, _Body], contacts: list[SphereContact]) -> dict[str, list[int]]:
    """Arrow name → the indices of its applied contacts (module doc)."""
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(contacts):
        if not c.applies_force:
            continue
        chain = _ancestors(bodies, c.sphere.frame)
        groups.setdefault(chain[-2] if len(chain) > 1 else chain[-1], []).append(i)
    out = {}
    for idx in groups.values():
        chains = [_ancestors(bodies, contacts[i].sphere.frame) for i in idx]
        common = next(b for b in chains[0] if all(b in ch for ch in chains))
        out[f"grf_{common}"] = idx
    return out


def _ground_height(contacts: list[SphereContact]) -> float:
    """The meshcat z of the contacts' plane if they share one level plane, else 0."""
    heights = set()
    for c in contacts:
        n = np.asarray(c.plane.normal, float)
        n = n / np.linalg.norm(n)
        if not np.allclose(n, [0.0, 1.0, 0.0], atol=1e-9):
            return 0.0
        heights.add(round(float(np.asarray(c.plane.point, float) @ n), 12))
    return heights.pop() if len(heights) == 1 else 0.0


def _styles(paths: OsimPaths | None, muscles: OsimMuscles | None
            ) -> tuple[dict[str, MuscleStyle], float]:
    names = [] if paths is None else paths.names
    if muscles is None:
        return {n: MuscleStyle(0.0, MUSCLE_RADIUS * 0.6) for n in names}, DEFAULT_A_MIN
    F0 = {m.name: m.max_isometric_force for m in muscles.muscles}
    top = max(F0.values(), default=1.0)
    a_min = min((m.minimum_activation for m in muscles.muscles), default=DEFAULT_A_MIN)
    return ({n: MuscleStyle(0.0, max(MUSCLE_MIN_RADIUS, MUSCLE_RADIUS * np.sqrt(F0[n] / top))
                            if n in F0 else MUSCLE_MIN_RADIUS) for n in names}, float(a_min))


# --- the producer --------------------------------------------------------------------------------
def osim_frames(skeleton: OsimSkeleton, paths: OsimPaths | None,
                contacts: list[SphereContact], traj: Trajectory, *, step: float = 1 / 60,
                muscles: OsimMuscles | None = None) -> Scene:
    """The :class:`Scene` of ``traj`` on the OpenSim model (module doc), sampled every
    ``step`` s of trajectory time (and at its last sample). ``muscles`` (an
    :class:`~musclesim.exchange.OsimMuscles`, optional) sets the drawn radii (∝ √F0) and
    ``a_min`` (the smallest ``minimum_activation``).

    Raises :class:`~musclesim.errors.ModelFileError` naming a missing ``q/...`` (or, with
    contacts, ``qdot/...``) column, or a contact on a body the skeleton does not have."""
    coords = list(skeleton.coordinate_names)
    if paths is not None and list(paths.skeleton.coordinate_names) != coords:
        raise ValueError("osim replay: the paths were read on a skeleton with other "
                         f"coordinates ({', '.join(paths.skeleton.coordinate_names)}); "
                         f"valid: this skeleton's ({', '.join(coords)})")
    for c in contacts:
        if c.sphere.frame not in skeleton.body_frames:
            raise ModelFileError(skeleton.source, f"contact '{c.name}' is on body "
                                 f"'{c.sphere.frame}', which the skeleton does not have",
                                 field=c.name, valid=", ".join(skeleton.body_frames))
    names = [f"q/{c}" for c in coords]
    if contacts:
        names += [f"qdot/{c}" for c in coords]
    muscle_names = [] if paths is None else paths.names
    have = [m for m in muscle_names if f"activation/{m}" in traj.state_names]
    valid = ("q/<coordinate>" + (" and qdot/<coordinate>" if contacts else "")
             + " for every coordinate of the skeleton: " + ", ".join(coords))
    t, X = resample(traj, names + [f"activation/{m}" for m in have],
                    "coordinate column(s) of the OpenSim model", step=step, valid=valid)
    nc, n = len(coords), len(t)
    cm = skeleton.coupled()
    frame_index = {b: cm.multibody.frame_names.index(f) for b, f in skeleton.body_frames.items()}
    bodies = _bodies(skeleton)
    feet = _feet(bodies, contacts)
    links = {b: np.empty((n, 4, 4)) for b in skeleton.body_frames}
    drawn = {m: [] for m in muscle_names}
    com = np.empty((n, 3))
    arrows_at = {a: np.empty((n, 3)) for a in feet}
    arrows_F = {a: np.empty((n, 3)) for a in feet}
    for k in range(n):
        q = X[k, :nc]
        placements = cm.frame_placements(q)
        for b, i in frame_index.items():
            links[b][k] = _placement(*placements[i])
        if paths is not None:
            for m, pts in zip(muscle_names, paths.point_positions(q, all_points=True),
                              strict=True):
                drawn[m].append(to_meshcat(pts))
        com[k] = to_meshcat(np.asarray(cm.com(q), float).reshape(3))
        if feet:
            state = sphere_contact_forces(skeleton, contacts, q, X[k, nc:2 * nc])
            for a, idx in feet.items():
                F, P = state.forces[idx], state.points[idx]
                w = np.maximum([F[j] @ contacts[i].plane.normal for j, i in enumerate(idx)], 0.0)
                cop = w @ P / w.sum() if w.sum() > 1e-9 else P.mean(axis=0)
                arrows_at[a][k] = to_meshcat(cop)
                arrows_F[a][k] = to_meshcat(F.sum(axis=0))
    activation = np.full((n, len(muscle_names)), np.nan)
    for j, m in enumerate(muscle_names):
        if m in have:
            activation[:, j] = X[:, len(names) + have.index(m)]
    styles, a_min = _styles(paths, muscles)
    ground = _ground_height(contacts)
    x = np.concatenate([M[:, 0, 3] for M in links.values()])
    lo, hi = float(x.min()), float(x.max())
    body_weight = float(cm.multibody.total_mass * np.linalg.norm(skeleton.gravity))
    return Scene(
        t=t, links=links, visuals=osim_visuals(skeleton, contacts),
        muscles={m: np.array(v) for m, v in drawn.items()}, activation=activation,
        muscle_styles=styles, a_min=a_min,
        arrows={a: ForceArrow(arrows_at[a], arrows_F[a], GRF_RGB) for a in feet},
        com=com, body_weight=body_weight, ground_height=ground,
        ground_x=(lo - 0.75, hi + 0.75),
        fit_points=np.array([[lo - 0.1, 0.0, ground - 0.05], [hi + 0.1, 0.0, ground - 0.05]]),
        legend=LEGEND)


def osim_replay(skeleton: OsimSkeleton, paths: OsimPaths | None,
                contacts: list[SphereContact], traj: Trajectory, *,
                muscles: OsimMuscles | None = None, speed: float = 1.0, fps: float = 60.0,
                title: str | None = None) -> Replay:
    """The replay of ``traj`` on the OpenSim model: :func:`osim_frames` every ``speed / fps``
    s of trajectory time, drawn by :func:`~musclesim.results.replay.scene_replay` (serve it
    with :func:`~musclesim.results.replay.serve_replay`)."""
    if speed <= 0 or fps <= 0:
        raise ValueError(f"speed and fps must be positive (got speed={speed}, fps={fps})")
    scene = osim_frames(skeleton, paths, contacts, traj, step=speed / fps, muscles=muscles)
    return scene_replay(scene, speed=speed,
                        title=title or f"musclesim replay: {Path(skeleton.source).stem}")


def write_osim_html(skeleton: OsimSkeleton, paths: OsimPaths | None,
                    contacts: list[SphereContact], traj: Trajectory, path: str | Path, *,
                    muscles: OsimMuscles | None = None, speed: float = 1.0,
                    fps: float = 60.0, title: str | None = None) -> Path:
    """Write the self-contained HTML replay of ``traj`` on the OpenSim model to ``path`` (no
    server, nothing fetched; ``#t=0.2`` shows t = 0.2 s paused, ``#speed=0.25`` slow motion)."""
    return write_replay_html(osim_replay(skeleton, paths, contacts, traj, muscles=muscles,
                                         speed=speed, fps=fps, title=title), path)


__all__ = ["OSIM_TO_MESHCAT", "osim_frames", "osim_replay", "osim_visuals", "to_meshcat",
           "write_osim_html"]
