"""Write a musclesim model as an OpenSim 4 model file (``.osim``).

:func:`export_osim` (also ``Model.to_osim(path)`` and ``musclesim export-osim``) writes the XML
directly (lxml), so exporting does not need the ``opensim`` package; the tests load the file
with ``opensim`` 4.6 and compare it with musclesim (``tests/test_opensim_export.py``).

What maps to what
    * Bodies: one OpenSim ``Body`` per URDF link (the URDF's root link is OpenSim's ``ground``)
      with the mass, COM and inertia Pinocchio reads from the URDF. The URDF masses already carry
      both legs (assets/README.md §2), so nothing is doubled here.
    * Axes: musclesim frames are x anterior, z superior, y left (every joint axis); OpenSim's
      are x anterior, y superior, z right. Every vector is written as (x, z, -y)
      (:data:`musclesim.exchange.frames.OSIM_FROM_MS`, exact). Each body frame is its link frame
      in OpenSim axes.
    * Joints: one ``PinJoint`` per URDF revolute joint, named as the URDF joint, with one
      ``Coordinate`` of the same name (mtp, ankle, knee, hip: musclesim's names, not
      gait10dof18musc's). A PinJoint turns about the z axis of its two offset frames; ours turn
      about +y (left) = OpenSim -z, so both offset frames are rotated by pi about x
      (``orientation = pi 0 0``), which makes the exported coordinate values *equal* musclesim's
      q (q_ankle = dorsiflexion, q_knee = extension, q_hip = flexion, q_mtp = heel rise).
      ``range`` is the URDF ``<limit>`` (``model.joint_ranges``; ±2 pi for a continuous
      joint), ``clamped = true``, ``default_value`` the standing state
      (``model.standing_state()[:4]``). In OpenSim a clamped coordinate is held inside its
      range where values are *set* (``Coordinate.setValue`` with constraints enforced, inverse
      kinematics, the GUI's sliders), not during a forward simulation: that is what the
      optional limit forces are for.
    * Joint limit forces (``export_osim(..., limit_forces=True)``, ``musclesim export-osim
      --limit-forces``): one ``CoordinateLimitForce`` per coordinate, named
      ``<coordinate>_limit``, from its range ends with :data:`LIMIT_STIFFNESS`,
      :data:`LIMIT_DAMPING` and :data:`LIMIT_TRANSITION` (the reasons are with the
      constants). musclesim itself has no such forces (it keeps motions inside the ranges by
      path constraints, :mod:`musclesim.model.limits`), so with them the two models differ
      beyond the range ends; inside the ranges the forces are exactly zero. They are off by
      default, and musclesim's importer does not read them back.
    * Muscles: ``DeGrooteFregly2016Muscle`` with fixed ``PathPoint`` s in their bodies,
      ``max_isometric_force = legs * F0`` (the two-leg lumping made explicit: musclesim applies
      each per-leg force twice; one OpenSim actuator with twice F0 gives the same joint moments,
      and its ``normalized_tendon_force`` state equals musclesim's per-leg F_T/F0). The model
      differences are written as XML comments in the file (tendon, curves, activation).
    * Heel spring: an ``ExpressionBasedCoordinateForce`` on the contact coordinate with the same
      law, ``max(0,-k*q-c*qdot)*(1-step(q))`` (Lepton: ``step(x) = 1`` for x >= 0, so
      ``1-step(q)`` is 1 exactly where q < 0), and a ``Marker`` "heel" at the heel point.
    * Passive joint moments (``[passive_joint_moments]`` with ``enabled = true``): one
      ``ExpressionBasedCoordinateForce`` per joint with constants, named
      ``passive_moment_<joint>``, whose expression is musclesim's law with the bilateral
      factor written out (:func:`passive_expression`),
      ``legs*(k1*exp(k2*(q-theta2))+k3*exp(k4*(q-theta1)))``: the generalized force on a
      coordinate whose value is musclesim's q, so OpenSim's sign convention is musclesim's and
      the same floating-point operations give the same moments. With ``enabled = false``
      nothing is applied (the constants stay in the settings comment).
    * Gravity: (0, -g, 0) in OpenSim ground.
    * Visual geometry: URDF cylinders, spheres and boxes as ``Cylinder``/``Sphere``/``Brick`` on
      offset frames, for the OpenSim GUI (display only).
    * The musclesim settings OpenSim has no place for (bilateral factor, joint roles, Eq. 31/32
      and a_min, standing activation, friction coefficient, passive moments, muscle kinds) are
      kept in one XML comment, ``musclesim-settings``, which :mod:`.osim_import` reads back.
"""

from __future__ import annotations

import logging
import math
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..errors import EquilibriumError, UsageError
from .frames import OSIM_FROM_MS, body_xyz_from_matrix, frame_with_z_along

log = logging.getLogger("musclesim.exchange.osim_export")

OPENSIM_DOCUMENT_VERSION = "40600"
"""``<OpenSimDocument Version>`` written (OpenSim 4.6)."""

SETTINGS_MARKER = "musclesim-settings"
"""First word of the XML comment holding the musclesim-only settings (TOML)."""

HEEL_FORCE_NAME = "heel_spring"
HEEL_MARKER_NAME = "heel"
PASSIVE_FORCE_PREFIX = "passive_moment_"
"""Name of a passive joint moment's force: the prefix and the coordinate's name."""
LIMIT_FORCE_SUFFIX = "_limit"
"""Name of a coordinate's CoordinateLimitForce: the coordinate's name and the suffix."""

LIMIT_STIFFNESS = 200.0
"""CoordinateLimitForce stiffness past either range end, N m/deg (OpenSim's unit). The
strongest group of the shipped jumper, all its muscles at F0 about one joint, makes about
880 N m (the ankle plantarflexors at standing, both legs, from ``model.moment_arms``): it is
held 4.4 deg past the end (plus the transition), a stop, while the bounce's natural frequency
(sqrt(k/M_ii) with M_ii 9.4-89 kg m^2 at standing) stays 11-35 rad/s, slow for an integrator.
*Our choice*."""
LIMIT_DAMPING = 5.0
"""CoordinateLimitForce damping past a range end, N m s/deg: 0.14-0.44 of critical over the
same inertias (2 sqrt(k M_ii) = 11-35 N m s/deg), so a stop dissipates the impact without
holding the joint at its end. *Our choice*."""
LIMIT_TRANSITION = 2.0
"""CoordinateLimitForce transition, deg: the stiffness rises smoothly from 0 at the range end
to LIMIT_STIFFNESS 2 deg past it (C1 for OpenSim's error-controlled integrators), small
beside the ranges (83-140 deg). *Our choice*."""


def _f(v: float) -> str:
    """Shortest text that reads back to the same float (-0 written as 0)."""
    v = float(v)
    return "0" if v == 0.0 else repr(v)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _sub(parent: etree._Element, tag: str, text: str | None = None, **attrib: str):
    el = etree.SubElement(parent, tag, **attrib)
    if text is not None:
        el.text = text
    return el


def _comment(parent: etree._Element, text: str, indent: str = "") -> None:
    """An XML comment, wrapped at 96 columns ("--" may not appear inside one)."""
    text = textwrap.fill(text.replace("--", "- -"), width=96, subsequent_indent=indent + "  ",
                         break_on_hyphens=False, break_long_words=False)
    parent.append(etree.Comment(" " + text + " "))


@dataclass(frozen=True)
class _Joint:
    name: str
    parent_link: str
    child_link: str
    rotation: np.ndarray  # child joint frame in parent joint frame (musclesim axes)
    translation: np.ndarray
    axis: np.ndarray  # in the child joint frame (musclesim axes)


def _skeleton_layout(model):
    """(links, bodies, joints) of the Pinocchio skeleton.

    ``links``: URDF link -> (joint id, placement of the link frame in the joint frame);
    ``bodies``: joint id -> the OpenSim body name (the link whose frame is the joint frame; 0 is
    ground); ``joints`` in chain order. Links merged by fixed joints keep their placement.
    """
    pm = model.skeleton.model
    data = pm.createData()
    pin.forwardKinematics(pm, data, pin.neutral(pm))
    links: dict[str, tuple[int, pin.SE3]] = {}
    bodies: dict[int, str] = {0: "ground"}
    for f in pm.frames:
        if f.type != pin.FrameType.BODY:
            continue
        jid = int(f.parentJoint)
        links[f.name] = (jid, f.placement)
        if jid not in bodies and np.allclose(f.placement.homogeneous, np.eye(4)):
            bodies[jid] = f.name
    joints = []
    for jid in range(1, pm.njoints):
        S = np.asarray(data.joints[jid].S).reshape(6)
        axis = S[3:6] / np.linalg.norm(S[3:6])
        pl = pm.jointPlacements[jid]
        joints.append(_Joint(pm.names[jid], bodies[int(pm.parents[jid])], bodies[jid],
                             np.array(pl.rotation), np.array(pl.translation), axis))
    return links, bodies, joints


def _standing(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, a, F_T/F0 of the standing state; the posture with zero tendon force if it fails."""
    try:
        x0 = model.standing_state()
        s = model.unpack(x0)
        return s.q.copy(), s.a.copy(), s.F / model.muscles.F0
    except EquilibriumError as exc:
        from ..model.equilibrium import standing_posture

        log.warning("standing state not available (%s): coordinate defaults = standing posture, "
                    "tendon forces 0", exc)
        a = np.full(model.n_muscles, model.description.standing.uniaxial_activation)
        return standing_posture(model), a, np.zeros(model.n_muscles)


def _settings_toml(model) -> str:
    """The musclesim-only settings as TOML (read back by the importer)."""
    from .toml_text import dumps

    d = model.description
    act = d.activation
    data: dict = {
        "model": {"name": d.name, "legs": d.legs},
        "joints": dict(d.joints),
        "activation": {"equation": act.equation, "tau_rise_s": act.tau_rise,
                       "tau_fall_s": act.tau_fall, "a_min": act.a_min},
        "heel_spring": {"heel_link": d.heel.link, "heel_point_m": list(d.heel.point)},
        # the posture is the coordinates' default_value; the activation of the standing
        # procedure's uniaxial muscles has no place in OpenSim
        "standing": {"uniaxial_activation": d.standing.uniaxial_activation},
    }
    if d.friction is not None:
        data["ground"] = {"friction_coefficient": d.friction}
    pm = d.passive_moments
    if pm is not None:
        sec: dict = {"enabled": pm.enabled, "source": pm.source}
        for j, (k, th) in pm.constants.items():
            sec[j] = {"k": list(k), "theta": list(th)}
        data["passive_joint_moments"] = sec
    muscles = {}
    for m in d.muscles:
        row: dict = {}
        if m.kind:
            row["kind"] = m.kind
        if m.F0_nominal is not None:
            row["max_isometric_force_nominal_N"] = m.F0_nominal
        if m.source:
            row["source"] = m.source
        if row:
            muscles[m.name] = row
    if muscles:
        data["muscles"] = muscles
    return dumps(data)


MUSCLE_MODEL_NOTE = (
    "Muscles: DeGrooteFregly2016Muscle stands in for musclesim's Hill-type musculotendon "
    "(assets/README.md section 4). The same in both: the state normalized_tendon_force = "
    "musclesim's F_T/F0 (per leg); constant-width pennation; the force-velocity curve of De "
    "Groote et al. 2016 (same constants); the passive fibre curve's exponential "
    "exp(4 (l - 1)/0.6); fibre damping 0. Different: "
    "(1) tendon: OpenSim's curve is exponential, f_T = 0.2 exp(kT (lT/lTs - 1)) - 0.2 with kT "
    "= ln(6)/e_T set by tendon_strain_at_one_norm_force = e_T (musclesim's tendon strain at F0, "
    "{strain} here) so that f_T(1 + e_T) = 1; it is softer below F0 ({os_half:.2f} F0 at "
    "{half_pct:g} % strain, musclesim {ms_half:.2f} F0) and stiffer above, and slightly "
    "negative at slack. musclesim's tendon is linear, F_T = kT (lT - lTs) with kT = F0/(e_T "
    "lTs), and zero when slack. "
    "(2) active force-length: OpenSim uses unrounded coefficients with f_L(1) = 1; musclesim "
    "the printed ones (f_L(1) = 0.99933). "
    "(3) passive fibre force: OpenSim's curve is shifted to vanish at l = 0.2 (f_PE(1) = "
    "0.018); musclesim's is zero below l = 1. "
    "(4) activation: OpenSim integrates da/dt = (u - a)/tau, tau = activation_time_constant "
    "(0.5 + 1.5 a) for u > a and deactivation_time_constant/(0.5 + 1.5 a) for u < a, blended "
    "by tanh(activation_dynamics_smoothing (u - a)) (0.1: an almost even blend), with no lower "
    "bound; musclesim integrates Pandy et al. (1992) Eq. 32, da/dt = (u - a) u/tau_rise + "
    "[u - (a - a_min) - (u - a) u]/tau_fall (or Eq. 31), which holds a at a_min for u = 0 and "
    "lets a reach 1 + a_min tau_rise/tau_fall at u = 1. The time constants are written as "
    "activation_time_constant = tau_rise and deactivation_time_constant = tau_fall. "
    "(5) musclesim's numerical guards (fibre-projection floor, fibre-velocity clip, slack "
    "tendon held at 0) have no counterpart here. So lengths, moment arms and the joint "
    "moments of given tendon forces agree exactly; forward simulations in OpenSim differ.")

LUMPING_NOTE = (
    "Bilateral lumping: musclesim models both legs as one chain whose foot, shank and thigh "
    "carry the mass of both legs (the URDF masses, exported unchanged) and applies each muscle's "
    "per-leg force twice (legs = {legs}). Here each muscle is one actuator with "
    "max_isometric_force = {legs} x F0 (per-leg F0 in the comment before it): the same joint "
    "moments, and normalized_tendon_force = F_T/F0 of one leg.")


def _muscle(parent, m, row, points, legs: int, act, a0: float, f0: float) -> None:
    _comment(parent, f"{m}: max_isometric_force = {legs} x {_f(row.F0)} N (per-leg F0 "
             f"{_f(row.F0)} N, legs = {legs}); tendon_strain_at_one_norm_force = "
             f"{_f(row.tendon_strain)} (musclesim's tendon is linear with this strain at F0)")
    el = _sub(parent, "DeGrooteFregly2016Muscle", name=m)
    _sub(el, "min_control", "0")
    _sub(el, "max_control", "1")
    path = _sub(el, "GeometryPath", name="path")
    pset = _sub(path, "PathPointSet")
    objs = _sub(pset, "objects")
    for k, (body, loc) in enumerate(points, start=1):
        pp = _sub(objs, "PathPoint", name=f"{m}-P{k}")
        _sub(pp, "socket_parent_frame", body)
        _sub(pp, "location", _vec(loc))
    _sub(pset, "groups")
    _sub(el, "max_isometric_force", _f(legs * row.F0))
    _sub(el, "optimal_fiber_length", _f(row.lM0))
    _sub(el, "tendon_slack_length", _f(row.lTs))
    _sub(el, "pennation_angle_at_optimal", _f(row.alpha0))
    _sub(el, "max_contraction_velocity", _f(row.vmax))
    _sub(el, "ignore_tendon_compliance", "false")
    _sub(el, "ignore_activation_dynamics", "false")
    _sub(el, "activation_time_constant", _f(act.tau_rise))
    _sub(el, "deactivation_time_constant", _f(act.tau_fall))
    _sub(el, "default_activation", _f(a0))
    _sub(el, "default_normalized_tendon_force", _f(min(max(f0, 0.0), 5.0)))
    _sub(el, "active_force_width_scale", "1")
    _sub(el, "fiber_damping", "0")
    _sub(el, "passive_fiber_strain_at_one_norm_force", "0.6")
    _sub(el, "tendon_strain_at_one_norm_force", _f(row.tendon_strain))
    _sub(el, "ignore_passive_fiber_force", "false")
    _sub(el, "tendon_compliance_dynamics_mode", "explicit")


def _offset_frame(parent, name: str, socket_parent: str, translation, rotation) -> None:
    fr = _sub(parent, "PhysicalOffsetFrame", name=name)
    _sub(fr, "socket_parent", socket_parent)
    _sub(fr, "translation", _vec(translation))
    _sub(fr, "orientation", _vec(body_xyz_from_matrix(rotation)))
    return fr


def _visuals(model) -> dict[str, list]:
    """URDF visuals by link: (name, kind, dims, rgba, 4x4 placement in the link frame)."""
    try:
        import yourdfpy

        robot = yourdfpy.URDF.load(str(model.description.urdf), build_scene_graph=False,
                                   build_collision_scene_graph=False, load_meshes=False,
                                   load_collision_meshes=False).robot
    except Exception as exc:  # display only: never fail the export on it
        log.warning("visual geometry not exported: %s", exc)
        return {}
    named = {m.name: m for m in robot.materials}
    out: dict[str, list] = {}
    for link in robot.links:
        used: set[str] = set()
        for i, vis in enumerate(link.visuals):
            origin = np.eye(4) if vis.origin is None else np.asarray(vis.origin, float)
            mat = vis.material
            if mat is not None and mat.color is None and mat.name in named:
                mat = named[mat.name]
            rgba = (0.7, 0.7, 0.7, 1.0) if mat is None or mat.color is None else tuple(
                float(c) for c in mat.color.rgba)
            g = vis.geometry
            if g.cylinder is not None:
                item = ("Cylinder", (g.cylinder.radius, g.cylinder.length))
            elif g.sphere is not None:
                item = ("Sphere", (g.sphere.radius,))
            elif g.box is not None:
                item = ("Brick", tuple(float(s) for s in g.box.size))
            else:
                log.info("link '%s' visual %d: only cylinders, spheres and boxes are exported",
                         link.name, i)
                continue
            name = vis.name or f"visual{i}"
            name = name if name not in used else f"{name}_{i}"  # OpenSim names must be unique
            used.add(name)
            out.setdefault(link.name, []).append((name, *item, rgba, origin))
    return out


# URDF cylinders lie along z of their frame, OpenSim's along y: Rx(+90 deg) maps y to z
_CYL_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _visual_frame(comps, body_path: str, link: str, placement: pin.SE3, item) -> None:
    """One URDF visual as a PhysicalOffsetFrame with attached geometry (display only)."""
    name, kind, dims, rgba, origin = item
    T = placement.homogeneous @ origin  # the visual's frame in the body (= joint) frame
    rot = OSIM_FROM_MS @ T[:3, :3]  # its axes in OpenSim body axes
    if kind == "Cylinder":
        rot = rot @ _CYL_Y_TO_Z
    fr = _offset_frame(comps, f"{link}_{name}_frame", body_path, OSIM_FROM_MS @ T[:3, 3], rot)
    ag = _sub(fr, "attached_geometry")
    g = _sub(ag, kind, name=name)
    _sub(g, "socket_frame", "..")
    app = _sub(g, "Appearance")
    _sub(app, "opacity", _f(rgba[3]))
    _sub(app, "color", _vec(rgba[:3]))
    if kind == "Cylinder":
        _sub(g, "radius", _f(dims[0]))
        _sub(g, "half_height", _f(dims[1] / 2))
    elif kind == "Sphere":
        _sub(g, "radius", _f(dims[0]))
    else:  # Brick: the frame's axes are the URDF box's axes
        _sub(g, "half_lengths", _vec(np.asarray(dims, float) / 2))


def _passive_forces(fobjs, model) -> None:
    """The passive joint moments as ExpressionBasedCoordinateForces (enabled ones only)."""
    pm = model.description.passive_moments
    if pm is None or not pm.enabled:
        return
    legs = model.legs
    _comment(fobjs, f"Passive joint moments ([passive_joint_moments], {pm.source or 'no source'}"
             f"): tau = legs (k1 exp(k2 (q - theta2)) + k3 exp(k4 (q - theta1))) N m per "
             f"joint, per-leg constants, legs = {legs}.")
    for joint in model.joint_names:
        if joint not in pm.constants:
            continue
        k, th = pm.constants[joint]
        ebf = _sub(fobjs, "ExpressionBasedCoordinateForce", name=PASSIVE_FORCE_PREFIX + joint)
        _sub(ebf, "coordinate", joint)
        _sub(ebf, "expression", passive_expression(legs, k, th))


def _limit_forces(fobjs, model, coordinates: list[str]) -> None:
    """One CoordinateLimitForce per coordinate with finite range ends."""
    _comment(fobjs, f"Joint limit forces (not in musclesim: exported on request): beyond each "
             f"range end a restoring moment of {_f(LIMIT_STIFFNESS)} N m/deg ramped in over "
             f"{_f(LIMIT_TRANSITION)} deg, damping {_f(LIMIT_DAMPING)} N m s/deg; zero inside "
             "the range.")
    ranges = model.joint_ranges
    for name in coordinates:
        r = ranges[name]
        if not (math.isfinite(r.lower) and math.isfinite(r.upper)):
            log.info("coordinate '%s' has no finite range: no limit force", name)
            continue
        el = _sub(fobjs, "CoordinateLimitForce", name=name + LIMIT_FORCE_SUFFIX)
        _sub(el, "coordinate", name)
        _sub(el, "upper_stiffness", _f(LIMIT_STIFFNESS))
        _sub(el, "upper_limit", _f(math.degrees(r.upper)))
        _sub(el, "lower_stiffness", _f(LIMIT_STIFFNESS))
        _sub(el, "lower_limit", _f(math.degrees(r.lower)))
        _sub(el, "damping", _f(LIMIT_DAMPING))
        _sub(el, "transition", _f(LIMIT_TRANSITION))
        _sub(el, "compute_dissipation_energy", "false")


def build_osim_tree(model, *, limit_forces: bool = False) -> etree._ElementTree:
    """The OpenSim 4 XML document of ``model`` (see the module doc); ``limit_forces`` adds a
    CoordinateLimitForce per coordinate."""
    d = model.description
    if d.wraps:
        raise UsageError(f"{d.file.name}: the OpenSim export does not write wrapping "
                         f"cylinders yet ([model] wrap_surfaces, {len(d.wraps)} row(s)); "
                         "an .osim without them would have other moment arms. Remove "
                         "wrap_surfaces to export the model without wrapping.")
    links, bodies, joints = _skeleton_layout(model)
    pm = model.skeleton.model
    q0, a0, f0 = _standing(model)
    legs = d.legs

    def body_path(link: str) -> str:
        jid = links[link][0]
        return "/ground" if jid == 0 else f"/bodyset/{bodies[jid]}"

    def in_body(link: str, xyz) -> np.ndarray:
        """A point given in a link frame, in its OpenSim body frame."""
        return OSIM_FROM_MS @ links[link][1].act(np.asarray(xyz, float))

    doc = etree.Element("OpenSimDocument", Version=OPENSIM_DOCUMENT_VERSION)
    _comment(doc, f"Written by musclesim from {d.file.name} ({d.name}); musclesim reads it back "
             "with musclesim.load_model(<this file>). Frames: OpenSim axes, x anterior, y "
             "superior, z right; musclesim's (x, y, z) is written as (x, z, -y). Coordinates "
             "equal musclesim's q (rad): every joint turns about OpenSim -z (musclesim +y, "
             "left), so each PinJoint offset frame is rotated by pi about x.")
    settings = _settings_toml(model)
    doc.append(etree.Comment(f" {SETTINGS_MARKER} (TOML: the musclesim settings OpenSim has no "
                             "place for; musclesim's importer reads them, OpenSim ignores "
                             f"comments)\n{settings}"))
    mod = _sub(doc, "Model", name=d.name)
    _sub(mod, "Ground", name="ground")
    _sub(mod, "gravity", _vec((0.0, -d.gravity, 0.0)))
    _sub(mod, "credits", f"musclesim export of {d.file.name}")
    _sub(mod, "publications", "Pandy MG, Anderson FC, Hull DG (1992) A parameter optimization "
         "approach for the optimal control of large-scale musculoskeletal systems. J Biomech Eng "
         "114:450-460")
    _sub(mod, "length_units", "meters")
    _sub(mod, "force_units", "N")

    visuals = _visuals(model)
    bset = _sub(mod, "BodySet", name="bodyset")
    bobjs = _sub(bset, "objects")
    _comment(bobjs, "Masses, COM and inertia (about the COM) from the URDF via Pinocchio; the "
             "foot, shank and thigh carry both legs.")
    for j in joints:
        jid = pm.getJointId(j.name)
        inertia = pm.inertias[jid]
        b = _sub(bobjs, "Body", name=j.child_link)
        items = [(link, it) for link, (lj, _) in links.items() if lj == jid
                 for it in visuals.get(link, [])]
        if items:
            comps = _sub(b, "components")
            for link, it in items:
                _visual_frame(comps, f"/bodyset/{j.child_link}", link, links[link][1], it)
        _sub(b, "mass", _f(inertia.mass))
        _sub(b, "mass_center", _vec(OSIM_FROM_MS @ inertia.lever))
        I = OSIM_FROM_MS @ np.asarray(inertia.inertia) @ OSIM_FROM_MS.T
        _sub(b, "inertia", _vec((I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])))
    _sub(bset, "groups")

    jset = _sub(mod, "JointSet", name="jointset")
    jobjs = _sub(jset, "objects")
    ranges = model.joint_ranges
    for i, j in enumerate(joints):
        # joint frames with z along the joint axis, so that the coordinate is musclesim's q
        Q = frame_with_z_along(j.axis)
        parent_path = "/ground" if j.parent_link == "ground" else f"/bodyset/{j.parent_link}"
        pj = _sub(jobjs, "PinJoint", name=j.name)
        _sub(pj, "socket_parent_frame", f"{j.parent_link}_offset")
        _sub(pj, "socket_child_frame", f"{j.child_link}_offset")
        coords = _sub(pj, "coordinates")
        c = _sub(coords, "Coordinate", name=j.name)
        _sub(c, "default_value", _f(q0[i]))
        _sub(c, "default_speed_value", "0")
        r = ranges[j.name]
        lo = r.lower if math.isfinite(r.lower) else -2 * math.pi
        up = r.upper if math.isfinite(r.upper) else 2 * math.pi
        _sub(c, "range", f"{_f(lo)} {_f(up)}")
        _sub(c, "clamped", "true")
        frames = _sub(pj, "frames")
        _offset_frame(frames, f"{j.parent_link}_offset", parent_path,
                      OSIM_FROM_MS @ j.translation, OSIM_FROM_MS @ j.rotation @ Q)
        _offset_frame(frames, f"{j.child_link}_offset", f"/bodyset/{j.child_link}",
                      np.zeros(3), OSIM_FROM_MS @ Q)
    _sub(jset, "groups")

    cset = _sub(mod, "ControllerSet", name="controllerset")
    _sub(cset, "objects")
    _sub(cset, "groups")

    fset = _sub(mod, "ForceSet", name="forceset")
    fobjs = _sub(fset, "objects")
    _comment(fobjs, LUMPING_NOTE.format(legs=legs))
    strains = sorted(set(float(v) for v in model.muscles.tendon_strain))
    e_t = strains[0]
    half = 0.6 * e_t  # a strain below F0 where the two tendon curves differ
    _comment(fobjs, MUSCLE_MODEL_NOTE.format(
        strain=", ".join(_f(v) for v in strains), half_pct=round(100 * half, 3),
        os_half=0.2 * math.exp(math.log(6.0) / e_t * half) - 0.2, ms_half=half / e_t))
    for i, (row, pts) in enumerate(zip(d.muscles, d.paths, strict=True)):
        points = [(body_path(p.link), in_body(p.link, p.xyz)) for p in pts]
        _muscle(fobjs, row.name, row, points, legs, d.activation, a0[i], f0[i])
    contact = d.joints["contact"]
    k, c_ = d.heel.stiffness, d.heel.damping
    _comment(fobjs, f"Heel spring (assets/README.md section 6): generalized force on {contact}, "
             f"tau = max(0, -k q - c qdot) if q < 0 else 0, k = {_f(k)} N m/rad, "
             f"c = {_f(c_)} N m s/rad. Lepton's step(x) is 1 for x >= 0, so (1-step(q)) is 1 "
             "exactly where q < 0.")
    ebf = _sub(fobjs, "ExpressionBasedCoordinateForce", name=HEEL_FORCE_NAME)
    _sub(ebf, "coordinate", contact)
    _sub(ebf, "expression", heel_expression(k, c_))
    _passive_forces(fobjs, model)
    if limit_forces:
        _limit_forces(fobjs, model, [j.name for j in joints])
    _sub(fset, "groups")

    mset = _sub(mod, "MarkerSet", name="markerset")
    mobjs = _sub(mset, "objects")
    _comment(mobjs, "The heel contact point of the heel spring (musclesim [heel_spring]).")
    mk = _sub(mobjs, "Marker", name=HEEL_MARKER_NAME)
    _sub(mk, "socket_parent_frame", body_path(d.heel.link))
    _sub(mk, "location", _vec(in_body(d.heel.link, d.heel.point)))
    _sub(mset, "groups")
    return etree.ElementTree(doc)


def heel_expression(stiffness: float, damping: float) -> str:
    """The Lepton expression of the heel law (no whitespace: OpenSim strips it)."""
    return f"max(0,-{_f(stiffness)}*q-{_f(damping)}*qdot)*(1-step(q))"


def _signed(v: float) -> str:
    """``v`` with its sign as a binary operator: "+1.5", "-1.5" (after another term)."""
    text = _f(v)
    return text if text.startswith("-") else "+" + text


def passive_expression(legs: int, k, theta) -> str:
    """The Lepton expression of one joint's passive moment,
    ``legs*(k1*exp(k2*(q-theta2))+k3*exp(k4*(q-theta1)))``: the operations of
    :class:`musclesim.model.limits.PassiveLimitMoments` in the same order (``q-(-t)`` written
    ``q+t``, ``a+(-b)`` written ``a-b``: the same IEEE results), no whitespace."""
    (k1, k2, k3, k4), (th1, th2) = k, theta
    for v in (*k, *theta):
        if not math.isfinite(float(v)):
            raise UsageError(f"passive joint moment constant {v!r} is not finite: OpenSim's "
                             "expression cannot hold it")
    return (f"{int(legs)}*({_f(k1)}*exp({_f(k2)}*(q{_signed(-th2)}))"
            f"{_signed(k3)}*exp({_f(k4)}*(q{_signed(-th1)})))")


def export_osim(model, path: str | Path, *, limit_forces: bool = False) -> Path:
    """Write ``model`` as an OpenSim 4 model file at ``path``; return the path.

    The file loads in OpenSim 4.6 (``opensim.Model(path)``) with coordinates equal to
    musclesim's q; see the module doc for the mapping and what differs. ``limit_forces``
    adds one ``CoordinateLimitForce`` per coordinate at its range ends (not part of musclesim's
    model: off by default).
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path}: is a folder; give the .osim file to write, e.g. "
                         f"{path / 'model.osim'}")
    if path.suffix.lower() != ".osim":
        raise UsageError(f"{path}: an OpenSim model file ends in .osim")
    tree = build_osim_tree(model, limit_forces=limit_forces)
    etree.indent(tree, space="\t")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tree.write(str(path), xml_declaration=True, encoding="UTF-8", pretty_print=True)
    except (OSError, etree.SerialisationError) as exc:
        raise UsageError(f"{path}: cannot write the model file ({exc.strerror or exc}); give "
                         "a path you can write to") from None
    log.info("wrote %s", path)
    return path
