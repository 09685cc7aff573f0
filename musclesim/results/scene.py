"""What a replay shows, independent of the model that moves: the description the scene of
:mod:`musclesim.results.replay` (its camera, meshcat commands, HTML page and server) is built
from.

A producer samples a motion at times ``t`` (n,) and states everything in the meshcat world
(z up; the sagittal camera looks from −y, so +x is to the right of the screen): the placement
of every link, the static :class:`Visual` shapes fixed to the links, the muscles as chains of
world points with their activations and drawing styles, force arrows, the centre of mass, the
ground and any static boxes. Two producers exist: the jumper's
(:func:`musclesim.results.replay.jumper_scene`) and OpenSim models'
(:func:`musclesim.results.osim_replay.osim_frames`). Drawing choices (the jumper's muscles drawn
toward the camera, where its arrows sit) are the producer's: the scene draws what it is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import meshcat.geometry as mg
import numpy as np

DEFAULT_LEGEND = "force arrows (ground green, seat orange)"
"""The overlay's line about the arrows (the jumper's)."""


@dataclass(frozen=True)
class Visual:
    """One static shape fixed to a link: meshcat geometry, colour and placement in the link
    frame (a URDF ``<visual>``, or a shape a producer makes)."""

    link: str
    name: str
    geometry: mg.Geometry
    rgba: tuple[float, float, float, float]
    offset: np.ndarray          # 4×4, link frame → meshcat geometry frame
    extent: np.ndarray          # (k, 3) points in the link frame that bound the shape


@dataclass(frozen=True)
class MuscleStyle:
    """How one muscle is drawn: its points moved by ``y`` m along the world y axis (negative:
    toward the camera) and cylinders of ``radius`` m."""

    y: float
    radius: float


@dataclass(frozen=True)
class ForceArrow:
    """A force arrow: ``F`` (n, 3) N drawn from ``at`` (n, 3) m (meshcat world), in ``rgb``.
    The scene hides it while |F| is below a small fraction of the body weight or F_z <= 0 (not
    pushing up)."""

    at: np.ndarray
    F: np.ndarray
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class SceneBox:
    """A static box (the chair seat): ``size`` (x, y, z) m centred at ``centre`` (meshcat
    world)."""

    name: str
    size: tuple[float, float, float]
    centre: tuple[float, float, float]
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class Scene:
    """What the animation shows, sampled at times ``t`` (n,), in the meshcat world (module doc).

    ``activation`` has one column per muscle, in ``muscles`` order; NaN marks an activation the
    motion does not give (drawn grey). ``body_weight`` (N) scales the arrows. The ground is a
    4 cm slab whose top is at ``ground_height`` over ``ground_x`` (m). ``fit_points`` (k, 3) are
    extra points the camera keeps in view, beside the muscles and the visuals' extents."""

    t: np.ndarray
    links: dict[str, np.ndarray]          # link → (n, 4, 4) world placements
    visuals: list[Visual]
    muscles: dict[str, np.ndarray]        # muscle → (n, k, 3) world path points
    activation: np.ndarray                # (n, n_muscles)
    muscle_styles: dict[str, MuscleStyle]
    a_min: float
    arrows: dict[str, ForceArrow]
    com: np.ndarray                       # (n, 3)
    body_weight: float
    ground_height: float
    boxes: tuple[SceneBox, ...] = ()
    ground_x: tuple[float, float] = (-1.5, 1.5)
    fit_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    legend: str = DEFAULT_LEGEND

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 1:
            raise ValueError("a scene needs at least one time")

        def check(what: str, a: np.ndarray, shape: tuple) -> None:
            if np.shape(a) != shape:
                raise ValueError(f"scene: {what} has shape {np.shape(a)}, expected {shape} "
                                 f"(n = {n} times)")

        for name, M in self.links.items():
            check(f"link '{name}'", M, (n, 4, 4))
        for name, pts in self.muscles.items():
            if np.ndim(pts) != 3 or np.shape(pts)[0] != n or np.shape(pts)[2] != 3:
                raise ValueError(f"scene: muscle '{name}' has shape {np.shape(pts)}, expected "
                                 f"(n = {n}, k, 3)")
        check("activation", self.activation, (n, len(self.muscles)))
        missing = [m for m in self.muscles if m not in self.muscle_styles]
        if missing:
            raise ValueError(f"scene: no muscle style for {', '.join(missing)}")
        unknown = sorted({v.link for v in self.visuals} - set(self.links))
        if unknown:
            raise ValueError(f"scene: visuals on links without placements: "
                             f"{', '.join(unknown)}; links: {', '.join(self.links)}")
        for name, arrow in self.arrows.items():
            check(f"arrow '{name}' at", arrow.at, (n, 3))
            check(f"arrow '{name}' F", arrow.F, (n, 3))
        check("com", self.com, (n, 3))
        if not self.body_weight > 0:
            raise ValueError(f"scene: body_weight = {self.body_weight} N; valid: > 0")
