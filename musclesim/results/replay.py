"""Replay a motion in a browser with meshcat: a live server, or one self-contained HTML file.

One scene machinery for every model. A producer describes what the animation shows as a
:class:`~musclesim.results.scene.Scene` (link placements, static visuals, muscle point chains
with activations, force arrows, COM, ground, static boxes, in the meshcat world, z up);
:func:`scene_replay` turns it into meshcat commands and a camera, :func:`html_page` /
:func:`write_replay_html` into a page, :func:`serve_replay` sends it to a server. Producers:
the jumper's (this module: :func:`sample_frames`, :func:`jumper_scene`; :func:`build_replay`,
:func:`write_html` and :func:`serve` are its thin front ends) and OpenSim models'
(:mod:`musclesim.results.osim_replay`).

The jumper's scene: the URDF's visual geometry on the four segments, each muscle drawn through
its path points, the ground reaction force as an arrow at the toe, with a seat the seat board and
the seat's force as an orange arrow at its centre of pressure, the whole-body centre of mass.
Every scene: muscles coloured by activation (blue at ``a_min`` → red at 1, grey where the motion
gives none), arrows of length ∝ |F| / body weight, and a camera looking at the sagittal (x–z)
plane from the subject's right side (−y): +x (anterior) to the right of the screen, z up.

How it animates (meshcat 0.3.2: the three.js ``AnimationMixer`` of its bundled viewer)
    meshcat's animation tracks may name any property three.js's ``PropertyBinding`` can reach, not
    only position/quaternion/scale/visible: a track called ``.material.color`` (type ``color``)
    on a mesh node (the ``<object>`` child of a meshcat path) binds to that mesh's
    ``material.color`` and is interpolated linearly like a position. So each muscle segment is a
    thin unit cylinder (its own material) whose ``<object>`` mesh carries four tracks: position
    (segment midpoint), quaternion (y axis → segment direction), scale (y = segment length) and
    ``material.color`` (from the activation); no colour bins or visibility switching needed
    (``tests/test_replay.py`` checks the colours in Chromium, and fails if this track is
    renamed). Links, the force arrows and the COM marker carry
    transform tracks on their groups. Key times are trajectory seconds (from ``t[0]``); frames
    are sampled every ``speed / fps`` s of trajectory time.

Two outputs, one scene (a list of meshcat commands):
    :func:`write_html`   meshcat's viewer bundle (``main.min.js``, shipped inside the meshcat
                         Python package) inlined with the msgpack-encoded commands: one file, no
                         server, nothing fetched at view time. Unlike ``Visualizer.static_html()``
                         (which asks a running server), the commands are encoded here and decoded
                         synchronously in order, so a small controller script can then pause,
                         seek, loop and set the playback rate. URL fragment: ``#t=0.2`` shows
                         trajectory time 0.2 s, paused (deterministic screenshots);
                         ``#speed=0.25`` overrides the playback rate; otherwise it plays in a
                         loop with a 1 s hold at the end.
    :func:`serve`        the same commands sent to a meshcat server bound to 127.0.0.1; the
                         animation command is stored last in the server's scene tree so that a
                         browser connecting later still receives it after the objects it drives.

The jumper's drawing choices (:func:`jumper_scene`): muscles are drawn at y = −0.13 m (toward the
camera, i.e. on the subject's right side, in front of the trunk cylinder of radius 0.11 m) so
the bones do not hide them, as cylinders of radius ∝ √F0, thinner ones nearer
(:func:`muscle_styles`); the GRF arrow and the COM marker are drawn in front of the muscles.
The whole scene sits under ``/musclesim`` translated by −(view centre), so that meshcat's orbit
controls, which orbit about the world origin, orbit about the subject.
"""

from __future__ import annotations

import base64
import html
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import umsgpack
from meshcat.animation import AnimationClip, AnimationTrack
from meshcat.commands import SetObject, SetProperty, SetTransform
from meshcat.path import Path as MPath
from scipy.spatial.transform import Rotation

from ..errors import ModelFileError
from ..trajectory import Trajectory
from .scene import ForceArrow, MuscleStyle, Scene, SceneBox, Visual

log = logging.getLogger("musclesim.results.replay")

# --- drawing constants (m, RGB 0..1) -------------------------------------------------------------
MUSCLE_Y = -0.13           # muscles drawn this far toward the camera (subject's right side)
MUSCLE_DY = -0.004         # each thinner muscle a little nearer (see muscle_styles)
MUSCLE_RADIUS = 0.016      # drawn radius of the strongest muscle; others ∝ sqrt(F0)
GRF_Y = -0.16
GRF_M_PER_BODY_WEIGHT = 0.35   # arrow length for |F| = one body weight
GRF_SHAFT_RADIUS = 0.012
GRF_HEAD = (0.07, 0.03)        # length, radius
GRF_MIN_BODY_WEIGHTS = 0.02    # hidden below this (and after lift-off, F_v ≤ 0)
COM_Y = -0.2
COM_RADIUS = 0.03
SEAT_DEPTH_M = 0.45             # drawn seat board, front to back (m)
SEAT_RGB = (0.55, 0.38, 0.22)
GROUND_TOP = -0.02             # sole cylinder radius: the foot rests on the ground
LOW = np.array([0.0, 0.0, 1.0])    # activation a_min
HIGH = np.array([1.0, 0.0, 0.0])   # activation 1
UNKNOWN_RGB = np.array([0.6, 0.6, 0.6])  # no activation in the motion (NaN)
GRF_RGB = (0.1, 0.65, 0.2)
SEAT_FORCE_RGB = (0.85, 0.5, 0.1)  # the seat's force arrow, orange
COM_RGB = (0.05, 0.05, 0.05)
GROUND_RGB = (0.62, 0.62, 0.60)
BACKGROUND = ((1.0, 1.0, 1.0), (0.86, 0.87, 0.90))  # top, bottom
ROOT = "/musclesim"
ANIMATION_PATH = "/musclesim_animation"  # created last in the server's tree: replayed last


def muscle_styles(names, F0: np.ndarray) -> dict[str, MuscleStyle]:
    """Radius ∝ √F0 (a cross-section ∝ strength), the strongest muscle at MUSCLE_RADIUS; the
    thicker a muscle, the farther from the camera, so a thinner one drawn over it leaves its
    edges showing (SOL behind GAS, VAS behind RF), and muscles sharing path points overlap in a
    fixed order instead of z-fighting."""
    F0 = np.asarray(F0, float)
    radius = MUSCLE_RADIUS * np.sqrt(F0 / F0.max())
    rank = np.argsort(np.argsort(-F0, kind="stable"), kind="stable")  # 0 = strongest
    return {n: MuscleStyle(MUSCLE_Y + MUSCLE_DY * int(rank[i]), float(radius[i]))
            for i, n in enumerate(names)}


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def activation_color(a: np.ndarray, a_min: float) -> np.ndarray:
    """RGB (…, 3) for activations ``a``: blue at ``a_min``, red at 1, linear in between; grey
    (:data:`UNKNOWN_RGB`) where ``a`` is NaN (not known)."""
    a = np.asarray(a, float)
    s = np.clip((a - a_min) / (1.0 - a_min), 0.0, 1.0)[..., None]
    return np.where(np.isnan(a)[..., None], UNKNOWN_RGB, (1.0 - s) * LOW + s * HIGH)


# --- URDF visual geometry ----------------------------------------------------------------------
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # Rx(+90°)


def load_visuals(urdf: str | Path) -> list[Visual]:
    """The visual geometry of every link of ``urdf`` (cylinders, spheres, boxes, meshes).

    This is where yourdfpy earns its place: Pinocchio reads the kinematics and inertias but not
    the ``<visual>`` elements; yourdfpy parses them (geometry, origin, colour, named materials).
    URDF cylinders lie along z, three.js cylinders along y: a fixed Rx(90°) maps one to the other.
    """
    import yourdfpy

    urdf = Path(urdf)
    try:
        robot = yourdfpy.URDF.load(str(urdf), build_scene_graph=False,
                                   build_collision_scene_graph=False, load_meshes=False,
                                   load_collision_meshes=False).robot
    except Exception as exc:  # yourdfpy raises lxml/ValueError on malformed files
        raise ModelFileError(str(urdf), f"yourdfpy cannot read the visuals: {exc}") from None
    named = {m.name: m for m in robot.materials}
    out: list[Visual] = []
    for link in robot.links:
        for i, vis in enumerate(link.visuals):
            name = vis.name or f"visual{i}"
            origin = np.eye(4) if vis.origin is None else np.asarray(vis.origin, float)
            rgba = (0.7, 0.7, 0.7, 1.0)
            mat = vis.material
            if mat is not None and mat.color is None and mat.name in named:
                mat = named[mat.name]
            if mat is not None and mat.color is not None:
                rgba = tuple(float(c) for c in mat.color.rgba)
            g = vis.geometry
            if g.cylinder is not None:
                r, h = g.cylinder.radius, g.cylinder.length
                geom = mg.Cylinder(h, r)
                offset = origin @ _Y_TO_Z
                ext = [[sx * r, sy * r, sz * h / 2] for sx in (-1, 1) for sy in (-1, 1)
                       for sz in (-1, 1)]
                local = origin
            elif g.sphere is not None:
                r = g.sphere.radius
                geom, offset, local = mg.Sphere(r), origin, origin
                ext = [[sx * r, sy * r, sz * r] for sx in (-1, 1) for sy in (-1, 1)
                       for sz in (-1, 1)]
            elif g.box is not None:
                size = np.asarray(g.box.size, float)
                geom, offset, local = mg.Box(size), origin, origin
                ext = [[sx * size[0] / 2, sy * size[1] / 2, sz * size[2] / 2] for sx in (-1, 1)
                       for sy in (-1, 1) for sz in (-1, 1)]
            elif g.mesh is not None:
                file = (urdf.parent / g.mesh.filename).resolve()
                loader = {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry,
                          ".dae": mg.DaeMeshGeometry}.get(file.suffix.lower())
                if loader is None or not file.is_file():
                    log.warning("%s: link '%s' visual '%s': mesh %s not drawn (missing or not "
                                "stl/obj/dae)", urdf, link.name, name, g.mesh.filename)
                    continue
                geom = loader.from_file(str(file))
                scale = np.eye(4)
                if g.mesh.scale is not None:
                    scale[:3, :3] = np.diag(np.broadcast_to(np.asarray(g.mesh.scale, float), 3))
                offset, local, ext = origin @ scale, origin, [[0.0, 0.0, 0.0]]
            else:
                continue
            ext = (local @ np.c_[np.asarray(ext, float), np.ones(len(ext))].T).T[:, :3]
            out.append(Visual(link.name, name, geom, rgba, offset, ext))
    return out


# --- frames ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Frames:
    """What the scene shows, sampled on a regular grid of trajectory time."""

    t: np.ndarray                         # (n,) trajectory time, s
    links: dict[str, np.ndarray]          # link → (n, 4, 4) world placements
    muscles: dict[str, np.ndarray]        # muscle → (n, k, 3) world path points
    activation: np.ndarray                # (n, n_muscles)
    grf: np.ndarray                       # (n, 2) F_h, F_v, N
    toe: np.ndarray                       # (n, 3) MTP hinge position, m
    com: np.ndarray                       # (n, 2) COM (x, z), m
    seat: np.ndarray | None = None        # (n, 2) the seat's F_x, F_z on the body, N
    seat_at: np.ndarray | None = None     # (n, 3) where it acts (its centre of pressure), m


def _require(traj: Trajectory, names, what: str, *, valid: str | None = None) -> np.ndarray:
    missing = [n for n in names if n not in traj.state_names]
    if missing:
        raise ModelFileError("trajectory", f"{what} missing for the replay: "
                             + ", ".join(f"'{m}'" for m in missing), field=missing[0],
                             valid=valid)
    return np.column_stack([traj[n] for n in names])


def resample(traj: Trajectory, names, what: str, *, step: float, valid: str | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """(t, X): the times every ``step`` s from ``traj.t[0]`` to ``traj.t[-1]`` (the last
    sample included) and the state columns ``names`` linearly interpolated at them. A missing
    column raises :class:`~musclesim.errors.ModelFileError` naming it (``what`` says what the
    columns are, ``valid`` what would do)."""
    if len(traj.t) < 1:
        raise ValueError("empty trajectory")
    x_all = _require(traj, names, what, valid=valid)
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    n = max(1, int(np.ceil((t1 - t0) / step - 1e-9))) if t1 > t0 else 0
    t = np.linspace(t0, t1, n + 1) if n else np.array([t0])
    if len(traj.t) > 1:
        x = np.column_stack([np.interp(t, traj.t, x_all[:, j]) for j in range(x_all.shape[1])])
    else:
        x = x_all[:1].copy()
    return t, x


def _contact_link(model) -> str:
    """The link the contact (toe, MTP) hinge carries: its frame origin is the toe."""
    import pinocchio as pin

    jid = model.contact_index + 1
    for f in model.skeleton.model.frames:
        if f.type == pin.FrameType.BODY and f.parentJoint == jid:
            return f.name
    raise ValueError("no link on the contact joint")


def sample_frames(model, traj: Trajectory, *, step: float) -> Frames:
    """Interpolate ``traj`` every ``step`` s (plus its last sample) and evaluate the scene."""
    t, x = resample(traj, model.state_names, "state column(s)", step=step)
    toe_link = _contact_link(model)
    links: dict[str, list[np.ndarray]] = {}
    muscles: dict[str, list[np.ndarray]] = {m: [] for m in model.muscle_names}
    grf, toe, com, act, seat, seat_at = [], [], [], [], [], []
    for xk in x:
        s = model.unpack(xk)
        placements = model.skeleton.placements(s.q)
        for name, M in placements.items():
            links.setdefault(name, []).append(M)
        for name, pts in zip(model.muscle_names, model.paths.drawn_paths(s.q), strict=True):
            muscles[name].append(pts)  # wrapped segments over their arcs
        grf.append(model.ground_reaction(xk))
        com.append(model.center_of_mass(xk)[0])
        toe.append(placements[toe_link][:3, 3])
        act.append(s.a)
        if model.seat is not None:  # the seat's resultant at its centre of pressure
            F = model.seat_forces(s.q, s.qd)[0]
            pts = model.skeleton.point_positions(s.q, model.seat_points)
            w = F[:, 1] / F[:, 1].sum() if F[:, 1].sum() > 1e-9 else np.full(len(F), 1 / len(F))
            seat.append(F.sum(axis=0))
            seat_at.append(w @ pts)
    return Frames(t, {k: np.array(v) for k, v in links.items()},
                  {k: np.array(v) for k, v in muscles.items()}, np.array(act), np.array(grf),
                  np.array(toe), np.array(com), np.array(seat) if seat else None,
                  np.array(seat_at) if seat_at else None)


def jumper_scene(model, frames: Frames, visuals: list[Visual]) -> Scene:
    """The jumper's :class:`Scene` of ``frames`` (its drawing choices, module doc): muscles at
    their :func:`muscle_styles` depth planes, the GRF arrow (F_h, 0, F_v) at the toe and the
    seat's force at its centre of pressure moved to y = :data:`GRF_Y`, the COM marker at
    y = :data:`COM_Y`, the ground's top at :data:`GROUND_TOP`, the seat board."""
    n = len(frames.t)

    def planar(F2: np.ndarray) -> np.ndarray:  # (F_x, F_z) → (F_x, 0, F_z)
        return np.column_stack([F2[:, 0], np.zeros(n), F2[:, 1]])

    arrows = {"grf": ForceArrow(frames.toe + [0.0, GRF_Y, 0.0], planar(frames.grf), GRF_RGB)}
    if frames.seat is not None:
        arrows["seat_force"] = ForceArrow(frames.seat_at + [0.0, GRF_Y, 0.0],
                                          planar(frames.seat), SEAT_FORCE_RGB)
    boxes: tuple[SceneBox, ...] = ()
    if model.seat is not None:  # the chair seat: a board whose top is the seat surface
        st = model.seat
        boxes = (SceneBox("seat", (SEAT_DEPTH_M, 0.5, 0.04),
                          (st.front_edge - 0.5 * SEAT_DEPTH_M, 0.0, st.height - 0.02),
                          SEAT_RGB),)
    return Scene(
        t=frames.t, links=frames.links, visuals=visuals, muscles=frames.muscles,
        activation=frames.activation,
        muscle_styles=muscle_styles(model.muscle_names, model.muscles.F0),
        a_min=float(model.activation.a_min), arrows=arrows,
        com=np.column_stack([frames.com[:, 0], np.full(n, COM_Y), frames.com[:, 1]]),
        body_weight=float(model.body_weight), ground_height=GROUND_TOP, boxes=boxes,
        fit_points=np.array([[-0.3, 0.0, GROUND_TOP - 0.05]]))


# --- camera ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SagittalCamera:
    """A perspective camera on the −y side looking at ``target`` (+x right, z up on screen).

    ``fov_deg`` is the vertical field of view (three.js convention); ``distance`` is from the
    camera to the plane y = target_y.
    """

    target: np.ndarray
    distance: float
    fov_deg: float = 30.0

    @classmethod
    def fit(cls, points: np.ndarray, *, fov_deg: float = 30.0, min_aspect: float = 0.75,
            margin: float = 0.12) -> SagittalCamera:
        """Frame the x–z bounding box of ``points`` (k, 3) for windows at least ``min_aspect``
        (width/height) wide."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = (lo + hi) / 2
        half = max((hi[2] - lo[2]) / 2, (hi[0] - lo[0]) / 2 / min_aspect) * (1 + margin)
        d = half / np.tan(np.radians(fov_deg) / 2)
        return cls(np.array([centre[0], 0.0, centre[2]]), float(d), fov_deg)

    @classmethod
    def fit_scene(cls, scene: Scene) -> SagittalCamera:
        """Frame everything the animation of ``scene`` shows: every muscle point, the extent
        of every visual at every frame, and the scene's ``fit_points``."""
        pts = [np.concatenate([fr.reshape(-1, 3) for fr in scene.muscles.values()])
               if scene.muscles else np.zeros((0, 3))]
        for v in scene.visuals:
            M = scene.links[v.link]
            ext = np.c_[v.extent, np.ones(len(v.extent))]
            pts.append(np.einsum("nij,kj->nki", M, ext)[..., :3].reshape(-1, 3))
        pts.append(np.asarray(scene.fit_points, float).reshape(-1, 3))
        return cls.fit(np.concatenate(pts))

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates (k, 2) (column, row from the top-left) of world points (k, 3)."""
        rel = np.atleast_2d(points) - self.target
        depth = rel[:, 1] + self.distance
        f = (height / 2) / np.tan(np.radians(self.fov_deg) / 2)
        return np.column_stack([width / 2 + f * rel[:, 0] / depth,
                                height / 2 - f * rel[:, 2] / depth])


# --- meshcat commands of a scene ----------------------------------------------------------------
class _SetAnimation:
    """meshcat ``set_animation`` with its options and a chosen tree path (see module doc)."""

    def __init__(self, clips: dict[str, AnimationClip], *, play: bool = True,
                 repetitions: int = 1) -> None:
        self.clips, self.play, self.repetitions = clips, play, repetitions

    def lower(self) -> dict:
        return {"type": "set_animation", "path": ANIMATION_PATH,
                "animations": [{"path": p, "clip": c.lower()} for p, c in self.clips.items()],
                "options": {"play": self.play, "repetitions": self.repetitions,
                            "clampWhenFinished": True}}


def _mp(path: str) -> MPath:
    return MPath(tuple(p for p in path.split("/") if p))


def _translation(p) -> np.ndarray:
    M = np.eye(4)
    M[:3, 3] = p
    return M


def _y_to(d: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) rotating +y onto the unit vectors d (n, 3)."""
    q = np.column_stack([d[:, 2], np.zeros(len(d)), -d[:, 0], 1.0 + d[:, 1]])
    norm = np.linalg.norm(q, axis=1)
    flip = norm < 1e-9
    q[flip] = [1.0, 0.0, 0.0, 0.0]          # d = −y: half turn about x
    norm[flip] = 1.0
    return q / norm[:, None]


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so consecutive keys are on the same hemisphere."""
    q = q.copy()
    for k in range(1, len(q)):
        if np.dot(q[k], q[k - 1]) < 0:
            q[k] = -q[k]
    return q


def _track(name: str, jstype: str, times: list[float], values) -> AnimationTrack:
    return AnimationTrack(name, jstype, list(times),
                          [v.tolist() if isinstance(v, np.ndarray) else v for v in values])


def _clip(tracks: list[AnimationTrack]) -> AnimationClip:
    return AnimationClip(tracks={t.name: t for t in tracks}, fps=1)


@dataclass(frozen=True)
class Replay:
    """A replay: the :class:`Scene`, its camera and the static meshcat commands that draw it
    (:func:`scene_replay`); :meth:`animation` moves them."""

    scene: Scene
    camera: SagittalCamera
    static: list               # meshcat commands (SetObject, SetTransform, SetProperty)
    muscle_paths: dict[str, list[str]]   # muscle → its segment mesh paths
    speed: float
    title: str

    @property
    def muscle_styles(self) -> dict[str, MuscleStyle]:
        return self.scene.muscle_styles

    @property
    def body_weight(self) -> float:
        return self.scene.body_weight

    @property
    def a_min(self) -> float:
        return self.scene.a_min

    @property
    def duration(self) -> float:
        """Trajectory time covered, s."""
        return float(self.scene.t[-1] - self.scene.t[0])

    def animation(self, *, time_scale: float = 1.0, repetitions: int = 1) -> _SetAnimation:
        """The ``set_animation`` command; key times are (t − t0) / ``time_scale`` s."""
        f = self.scene
        times = ((f.t - f.t[0]) / time_scale).tolist()
        clips: dict[str, AnimationClip] = {}
        for link, M in f.links.items():
            quat = _continuous(Rotation.from_matrix(M[:, :3, :3]).as_quat())
            clips[f"{ROOT}/links/{link}"] = _clip([
                _track("position", "vector3", times, M[:, :3, 3]),
                _track("quaternion", "quaternion", times, quat)])
        for j, (muscle, pts) in enumerate(f.muscles.items()):
            offset = np.array([0.0, self.muscle_styles[muscle].y, 0.0])
            rgb = activation_color(f.activation[:, j], self.a_min)
            for k, path in enumerate(self.muscle_paths[muscle]):
                a, b = pts[:, k] + offset, pts[:, k + 1] + offset
                d = b - a
                length = np.maximum(np.linalg.norm(d, axis=1), 1e-6)
                scale = np.column_stack([np.ones_like(length), length, np.ones_like(length)])
                clips[f"{path}/<object>"] = _clip([
                    _track("position", "vector3", times, (a + b) / 2),
                    _track("quaternion", "quaternion", times,
                           _continuous(_y_to(d / length[:, None]))),
                    _track("scale", "vector3", times, scale),
                    _track("material.color", "color", times, rgb)])
        for name, arrow in f.arrows.items():
            self._arrow(clips, name, times, arrow.at, arrow.F)
        clips[f"{ROOT}/com"] = _clip([_track("position", "vector3", times, f.com)])
        return _SetAnimation(clips, play=True, repetitions=repetitions)

    def _arrow(self, clips: dict, name: str, times: list, at: np.ndarray, F: np.ndarray) -> None:
        """The clips of the force arrow ``name``: ``F`` (n, 3) N drawn from ``at`` (n, 3),
        :data:`GRF_M_PER_BODY_WEIGHT` long per body weight, hidden while below
        :data:`GRF_MIN_BODY_WEIGHTS` or not pushing (F_z <= 0)."""
        mag = np.linalg.norm(F, axis=1)
        shown = (mag > GRF_MIN_BODY_WEIGHTS * self.body_weight) & (F[:, 2] > 0)
        direction = np.where(mag[:, None] > 1e-9, F / np.maximum(mag, 1e-9)[:, None],
                             [0.0, 0.0, 1.0])
        shaft = np.maximum(GRF_M_PER_BODY_WEIGHT * mag / self.body_weight - GRF_HEAD[0], 1e-4)
        ones, zero = np.ones_like(shaft), np.zeros_like(shaft)
        clips[f"{ROOT}/{name}"] = _clip([
            _track("position", "vector3", times, at),
            _track("quaternion", "quaternion", times, _continuous(_y_to(direction))),
            _track("visible", "boolean", times, [bool(v) for v in shown])])
        clips[f"{ROOT}/{name}/shaft/<object>"] = _clip([
            _track("position", "vector3", times, np.column_stack([zero, shaft / 2, zero])),
            _track("scale", "vector3", times, np.column_stack([ones, shaft, ones]))])
        clips[f"{ROOT}/{name}/head/<object>"] = _clip([
            _track("position", "vector3", times,
                   np.column_stack([zero, shaft + GRF_HEAD[0] / 2, zero]))])

    def commands(self, *, time_scale: float = 1.0, repetitions: int = 1) -> list:
        """Every command, objects first and the animation last."""
        return [*self.static, self.animation(time_scale=time_scale, repetitions=repetitions)]


@dataclass(frozen=True)
class JumperReplay(Replay):
    """The jumper's replay (:func:`build_replay`), with the :class:`Frames` it was made of."""

    frames: Frames


def _material(rgb, *, basic: bool = False) -> mg.Material:
    cls = mg.MeshBasicMaterial if basic else mg.MeshLambertMaterial
    return cls(color=_rgb_int(rgb))


def scene_replay(scene: Scene, *, speed: float = 1.0, title: str = "musclesim replay"
                 ) -> Replay:
    """The meshcat commands and camera of ``scene`` (played at ``speed`` in the page)."""
    if speed <= 0:
        raise ValueError(f"speed must be positive (got speed={speed})")
    camera = SagittalCamera.fit_scene(scene)
    cmds: list = []
    cam = "/Cameras/default/rotated/<object>"
    cmds += [SetProperty("top_color", list(BACKGROUND[0]), _mp("/Background")),
             SetProperty("bottom_color", list(BACKGROUND[1]), _mp("/Background")),
             SetProperty("visible", False, _mp("/Grid")),
             SetProperty("visible", False, _mp("/Axes")),
             # the rotated camera frame is Rx(90°) of the world: local (0, 0, d) is world (0,−d,0)
             SetProperty("position", [0.0, 0.0, camera.distance], _mp(cam)),
             SetProperty("fov", camera.fov_deg, _mp(cam)),
             SetTransform(_translation(-camera.target), _mp(ROOT))]
    x0, x1 = scene.ground_x
    ground = mg.Box([x1 - x0, 0.8, 0.04])
    cmds += [SetObject(ground, _material(GROUND_RGB), _mp(f"{ROOT}/ground")),
             SetTransform(_translation([(x0 + x1) / 2, 0.0, scene.ground_height - 0.02]),
                          _mp(f"{ROOT}/ground"))]
    for box in scene.boxes:
        cmds += [SetObject(mg.Box(list(box.size)), _material(box.rgb), _mp(f"{ROOT}/{box.name}")),
                 SetTransform(_translation(list(box.centre)), _mp(f"{ROOT}/{box.name}"))]
    for v in scene.visuals:
        p = f"{ROOT}/links/{v.link}/{v.name}"
        cmds += [SetObject(v.geometry, _material(v.rgba), _mp(p)), SetTransform(v.offset, _mp(p))]
    for link, M in scene.links.items():
        cmds.append(SetTransform(M[0], _mp(f"{ROOT}/links/{link}")))
    muscle_paths: dict[str, list[str]] = {}
    rgb0 = activation_color(scene.activation[0], scene.a_min)
    for j, (muscle, pts_m) in enumerate(scene.muscles.items()):
        muscle_paths[muscle] = []
        for k in range(pts_m.shape[1] - 1):
            p = f"{ROOT}/muscles/{muscle}/{k}"
            muscle_paths[muscle].append(p)
            radius = scene.muscle_styles[muscle].radius
            cmds += [SetObject(mg.Cylinder(1.0, radius), _material(rgb0[j]), _mp(p)),
                     SetProperty("color", [*rgb0[j].tolist(), 1.0], _mp(f"{p}/<object>"))]
    for name, arrow in scene.arrows.items():
        cmds += [SetObject(mg.Cylinder(1.0, GRF_SHAFT_RADIUS), _material(arrow.rgb),
                           _mp(f"{ROOT}/{name}/shaft")),
                 SetObject(mg.Cylinder(GRF_HEAD[0], radiusTop=0.0, radiusBottom=GRF_HEAD[1]),
                           _material(arrow.rgb), _mp(f"{ROOT}/{name}/head"))]
    cmds.append(SetObject(mg.Sphere(COM_RADIUS), _material(COM_RGB), _mp(f"{ROOT}/com")))
    return Replay(scene, camera, cmds, muscle_paths, float(speed), title)


def build_replay(model, traj: Trajectory, *, speed: float = 1.0, fps: float = 60.0,
                 title: str = "musclesim replay") -> JumperReplay:
    """Build the scene for ``traj`` of ``model``: frames every ``speed / fps`` s of trajectory
    time (so ``fps`` frames per second of playback at ``speed``)."""
    if speed <= 0 or fps <= 0:
        raise ValueError(f"speed and fps must be positive (got speed={speed}, fps={fps})")
    frames = sample_frames(model, traj, step=speed / fps)
    visuals = load_visuals(model.description.urdf)
    rep = scene_replay(jumper_scene(model, frames, visuals), speed=speed, title=title)
    return JumperReplay(rep.scene, rep.camera, rep.static, rep.muscle_paths, rep.speed,
                        rep.title, frames)


# --- outputs -----------------------------------------------------------------------------------
def _viewer_js() -> str:
    js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    return js.replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#ms-overlay {{ position: absolute; left: 8px; top: 8px; padding: 6px 9px; border-radius: 4px;
  font: 13px/1.45 sans-serif; color: #222; background: rgba(255, 255, 255, 0.8);
  pointer-events: none; }}
#ms-bar {{ display: inline-block; width: 110px; height: 9px; vertical-align: middle;
  background: linear-gradient(to right, rgb(0, 0, 255), rgb(255, 0, 0)); }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="ms-overlay"><b>{title}</b><br><span id="ms-time">t = {t0:.3f} s</span><br>
activation {a_min:g} <span id="ms-bar"></span> 1<br>
{legend}: {grf_len:g} m per body weight</div>
<script>
/* meshcat viewer bundle (three.js, dat.gui, msgpack), inlined from the meshcat Python package */
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  function bytes(b64) {{
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }}
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) viewer.handle_command_bytearray(bytes(commands[i]));
}})();
</script>
<script>
/* musclesim controller: #t=<s> shows that trajectory time paused; #speed=<x> sets the rate */
(function () {{
  var info = {info};
  var args = new URLSearchParams((location.hash || location.search).replace(/^[#?]/, ""));
  var animator = viewer.animator;
  var speed = args.has("speed") ? parseFloat(args.get("speed")) : info.speed;
  animator.mixer.timeScale = speed;
  var label = document.getElementById("ms-time");
  function now() {{
    return animator.actions.reduce(function (m, a) {{ return Math.max(m, a.time); }}, 0);
  }}
  function show(t) {{
    label.textContent = "t = " + (info.t0 + t).toFixed(3) + " s (\u00d7" + speed + ")";
  }}
  window.musclesimReplay = {{ info: info, speed: speed, paused: false }};
  var t = args.has("t") ? parseFloat(args.get("t")) - info.t0 : NaN;
  if (isFinite(t)) {{
    t = Math.min(Math.max(t, 0), info.duration);
    animator.pause();
    animator.seek(t);
    show(t);
    label.textContent += " paused";
    window.musclesimReplay.paused = true;
    window.musclesimReplay.time = info.t0 + t;
    return;
  }}
  var held = null;
  setInterval(function () {{
    if (animator.playing) {{ show(now()); return; }}
    if (held === null) {{ held = Date.now(); show(info.duration); return; }}
    if (Date.now() - held > 1000 * info.hold) {{ held = null; animator.reset(); animator.play(); }}
  }}, 50);
}})();
</script>
</body>
</html>
"""


def html_page(replay: Replay) -> str:
    """The self-contained HTML text of ``replay`` (see the module doc for the URL fragment)."""
    encoded = [base64.b64encode(umsgpack.packb(c.lower(), force_float_precision="single"))
               .decode("ascii") for c in replay.commands(time_scale=1.0)]
    info = {"t0": float(replay.scene.t[0]), "duration": replay.duration,
            "speed": replay.speed, "hold": 1.0}
    return _PAGE.format(title=html.escape(replay.title), t0=info["t0"], a_min=replay.a_min,
                        legend=html.escape(replay.scene.legend),
                        grf_len=GRF_M_PER_BODY_WEIGHT, viewer_js=_viewer_js(),
                        commands="[\n" + ",\n".join(f'"{c}"' for c in encoded) + "]",
                        info=json.dumps(info))


def write_replay_html(replay: Replay, path: str | Path) -> Path:
    """Write ``replay`` as a self-contained HTML page (:func:`html_page`) to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html_page(replay), encoding="utf-8")
    log.info("wrote %s (%.0f kB, %d frames over %.3f s)", path, path.stat().st_size / 1e3,
             len(replay.scene.t), replay.duration)
    return path


def write_html(model, traj: Trajectory, path: str | Path, *, speed: float = 1.0,
               fps: float = 60.0, title: str = "musclesim replay") -> Path:
    """Write a self-contained HTML replay (open it in any browser; no server, no network).

    Append ``#t=0.2`` to the URL to see t = 0.2 s paused, ``#speed=0.25`` for slow motion.
    """
    return write_replay_html(build_replay(model, traj, speed=speed, fps=fps, title=title), path)


# The meshcat server, bound to 127.0.0.1. meshcat's own launcher (``meshcat.Visualizer()``)
# binds its ZeroMQ socket to 127.0.0.1 but its web server to every interface (tornado's
# ``listen(port)``); this child process runs meshcat's bridge with the web server on the
# loopback only, and exits when its parent has gone. It imports meshcat and tornado, not musclesim.
_SERVER_CODE = """
import os

import tornado.ioloop
from meshcat.servers import zmqserver

class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address="127.0.0.1", **kw)
        return app

bridge = LoopbackBridge(host="127.0.0.1")
parent = os.getppid()

def exit_with_parent():
    if os.getppid() != parent:  # the Python that started us is gone
        bridge.ioloop.stop()

tornado.ioloop.PeriodicCallback(exit_with_parent, 1000).start()
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


def start_server(*, timeout: float = 20.0) -> meshcat.Visualizer:
    """Start a meshcat server on 127.0.0.1 in a child process and connect to it.

    The child is ``vis.window.server_proc``; it is killed at interpreter exit, or earlier by
    :func:`stop_server`.
    """
    import atexit
    import contextlib
    import io
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-u", "-c", _SERVER_CODE], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, start_new_session=True, text=True)
    atexit.register(_kill, proc)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    while len(urls) < 2:
        line = proc.stdout.readline()
        if not line or time.monotonic() > deadline:
            _kill(proc)
            raise RuntimeError(f"the meshcat server did not start (exit code {proc.poll()})")
        key, _, value = line.strip().partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; we log it
        vis = meshcat.Visualizer(zmq_url=urls["zmq_url"])
    vis.window.server_proc = proc
    log.info("meshcat server (pid %d) at %s", proc.pid, urls["web_url"])
    return vis


def _kill(proc) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def stop_server(vis: meshcat.Visualizer) -> None:
    """Stop the server :func:`start_server` (or :func:`serve`) started for ``vis``."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None:
        _kill(proc)


def serve_replay(replay: Replay, *, repetitions: int = 1, open_browser: bool = False,
                 visualizer: meshcat.Visualizer | None = None) -> meshcat.Visualizer:
    """Send ``replay`` to a meshcat server: ``visualizer``'s, or a new one on 127.0.0.1.

    Returns the :class:`meshcat.Visualizer` (URL: ``vis.url()``); a server started here runs
    until :func:`stop_server` or interpreter exit. The animation plays ``repetitions`` times at
    the replay's speed when a browser shows it (replay it from the viewer's Animations panel).
    """
    vis = visualizer if visualizer is not None else start_server()
    vis[ROOT].delete()
    for cmd in replay.commands(time_scale=replay.speed, repetitions=repetitions):
        vis.window.send(cmd)
    log.info("meshcat replay at %s (%d frames over %.3f s, speed %g)", vis.url(),
             len(replay.scene.t), replay.duration, replay.speed)
    if open_browser:
        vis.open()
    return vis


def serve(model, traj: Trajectory, *, speed: float = 1.0, fps: float = 60.0,
          repetitions: int = 1, open_browser: bool = False,
          visualizer: meshcat.Visualizer | None = None) -> meshcat.Visualizer:
    """Send the jumper's replay of ``traj`` to a meshcat server (:func:`serve_replay`):
    ``visualizer``'s, or a new one on 127.0.0.1, playing ``repetitions`` times at ``speed``."""
    return serve_replay(build_replay(model, traj, speed=speed, fps=fps),
                        repetitions=repetitions, open_browser=open_browser,
                        visualizer=visualizer)
