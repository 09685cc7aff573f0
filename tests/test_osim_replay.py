"""The replay of an OpenSim model (musclesim.results.osim_replay) on gait10dof18musc.

A short made-up motion (the right knee flexing through 100° with the hip, so the
ConditionalPathPoints of the right vasti, rectus femoris and gastrocnemius switch; the left knee
bending a little; the pelvis lowered at every posture so that the lowest of four contact
spheres is 5 mm into the ground) is sampled at the trajectory's own times, and checked against
oracles that do not go through the replay code:

- link placements: the skeleton's frame placements (CoupledMultibody.frame_placement) under the
  axis map (x, y, z)_OpenSim → (x, −z, y)_meshcat, which takes OpenSim's gravity to −z and the
  subject's right to −y (the camera's side);
- each muscle's drawn point chain: as long as ``OsimPaths.lengths`` (the path-length oracle
  tests/test_osim_paths.py checks against OpenSim 4.6), through every switch of a conditional
  point;
- each foot's arrow: the sum of ``sphere_contact_forces`` of that foot's spheres, at a centre of
  pressure between its contact points;
- COM and body weight: ``CoupledMultibody.com`` mapped, and the masses written in the file;
- the drawn bones end at the child joints, the contact spheres sit where the contacts are;
- the HTML page: meshcat's bundle inlined, nothing fetched, its commands decode (base64 of
  msgpack, as replay.html_page encodes them) and animate the scene's placements;
- bad input: a missing q/ (or, with contacts, qdot/) column, a contact on an unknown body.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from lxml import etree

from musclesim.errors import ModelFileError
from musclesim.exchange import (
    SphereContact,
    read_osim_muscles,
    read_osim_paths,
    read_osim_skeleton,
    sphere_contact_forces,
)
from musclesim.exchange.osim_contact import body_point_kinematics
from musclesim.model.contact_sphere import ContactSphere, GroundPlane
from musclesim.results import osim_replay, replay
from musclesim.results.osim_replay import OSIM_TO_MESHCAT as A
from musclesim.results.scene import MuscleStyle, Scene
from musclesim.trajectory import Trajectory

MODEL = Path(__file__).resolve().parents[1] / "assets" / "opensim_models" / "gait10dof18musc.osim"
PLANE = GroundPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
RADIUS = 0.03
DEPTH = 0.005  # the lowest sphere's penetration at every posture, m
SPHERES = [  # name, body, centre in the body (bottoms level with the sole at the default pose)
    ("heel_r", "calcn_r", (0.03, 0.014, -0.005)),
    ("toe_r", "toes_r", (0.03, 0.016, -0.01)),
    ("heel_l", "calcn_l", (0.03, 0.014, 0.005)),
    ("toe_l", "toes_l", (0.03, 0.016, 0.01)),
]
FEET = {"grf_calcn_r": [0, 1], "grf_calcn_l": [2, 3]}
GREY = "tib_ant_l"  # no activation column for this one
T = np.linspace(0.0, 0.4, 5)
STEP = 0.1  # the sampling step: the scene's times are T


def sphere(name: str, body: str, centre) -> SphereContact:
    s = ContactSphere(name=name, frame=body, location=centre, radius=RADIUS, stiffness=1e6,
                      dissipation=2.0, static_friction=0.8, dynamic_friction=0.8,
                      viscous_friction=0.5, transition_velocity=0.2,
                      constant_contact_force=1e-5, hertz_smoothing=300.0,
                      hunt_crossley_smoothing=50.0, stribeck_smoothing=0.0)
    return SphereContact(name, s, PLANE)


@pytest.fixture(scope="module")
def model():
    sk = read_osim_skeleton(MODEL)
    return sk, read_osim_paths(MODEL, sk), read_osim_muscles(MODEL)


@pytest.fixture(scope="module")
def contacts():
    return [sphere(*s) for s in SPHERES]


def lowest_sphere(sk, contacts, q) -> float:
    """Height of the lowest sphere bottom (OpenSim y)."""
    return min(body_point_kinematics(sk, q, c.sphere.frame, c.sphere.location)[0][1]
               - c.sphere.radius for c in contacts)


@pytest.fixture(scope="module")
def traj(model, contacts) -> Trajectory:
    sk, paths, _ = model
    names = sk.coordinate_names
    s = np.linspace(0.0, 1.0, len(T))
    Q = np.zeros((len(T), len(names)))
    for c, end in (("knee_angle_r", -1.75), ("hip_flexion_r", 0.7), ("ankle_angle_r", -0.2),
                   ("knee_angle_l", -0.3), ("hip_flexion_l", 0.15), ("ankle_angle_l", 0.15),
                   ("lumbar_extension", -0.2), ("pelvis_tx", 0.05)):
        Q[:, names.index(c)] = end * s
    iy = names.index("pelvis_ty")
    for k in range(len(T)):
        Q[k, iy] = 0.95
        Q[k, iy] -= lowest_sphere(sk, contacts, Q[k]) + DEPTH
    V = np.gradient(Q, T, axis=0)
    act_names = [m for m in paths.names if m != GREY]
    act = np.linspace(0.02, 1.0, len(act_names))[None, :] * s[:, None]
    state_names = ([f"q/{c}" for c in names] + [f"qdot/{c}" for c in names]
                   + [f"activation/{m}" for m in act_names])
    return Trajectory(T, np.hstack([Q, V, act]), np.zeros((len(T), 0)), tuple(state_names), ())


@pytest.fixture(scope="module")
def scene(model, contacts, traj) -> Scene:
    sk, paths, muscles = model
    return osim_replay.osim_frames(sk, paths, contacts, traj, step=STEP, muscles=muscles)


def q_v(sk, traj, k):
    q = np.array([traj[f"q/{c}"][k] for c in sk.coordinate_names])
    v = np.array([traj[f"qdot/{c}"][k] for c in sk.coordinate_names])
    return q, v


def test_the_scene_is_sampled_at_the_trajectorys_times(scene):
    np.testing.assert_allclose(scene.t, T, rtol=0, atol=1e-15)


def test_axis_map_is_a_rotation_taking_up_to_z_and_right_to_the_camera(model):
    sk = model[0]
    np.testing.assert_allclose(A.T @ A, np.eye(3), atol=0)
    assert np.linalg.det(A) == pytest.approx(1.0)
    np.testing.assert_allclose(A @ sk.gravity, [0.0, 0.0, -np.linalg.norm(sk.gravity)])
    np.testing.assert_allclose(A @ [0.0, 0.0, 1.0], [0.0, -1.0, 0.0])  # right → −y (camera)
    np.testing.assert_allclose(A @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])   # forward stays +x


def test_links_are_the_skeletons_frame_placements_under_the_axis_map(model, scene, traj):
    sk = model[0]
    cm = sk.coupled()
    assert set(scene.links) == set(sk.body_frames)
    for k in range(len(T)):
        q, _ = q_v(sk, traj, k)
        for body, frame in sk.body_frames.items():
            R, p = (np.asarray(x, float) for x in cm.frame_placement(q, frame))
            M = scene.links[body][k]
            np.testing.assert_allclose(M[:3, :3], A @ R, atol=1e-14)
            np.testing.assert_allclose(M[:3, 3], A @ p.reshape(3), atol=1e-14)
            np.testing.assert_array_equal(M[3], [0.0, 0.0, 0.0, 1.0])
        # the right leg is on the camera's side (−y), the left leg behind it
        assert scene.links["femur_r"][k][1, 3] < 0 < scene.links["femur_l"][k][1, 3]


def test_each_muscle_chain_is_as_long_as_its_path(model, scene, traj):
    sk, paths, _ = model
    assert list(scene.muscles) == paths.names
    counts = []
    for k in range(len(T)):
        q, _ = q_v(sk, traj, k)
        lengths = paths.lengths(q)
        for i, m in enumerate(paths.names):
            pts = scene.muscles[m][k]
            chain = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            assert chain == pytest.approx(lengths[i], rel=1e-12), (m, k)
        counts.append([len(v) for v in paths.active_points(q).values()])
    # the motion switches conditional points, so the fixed-length chains are exercised
    counts = np.array(counts)
    switched = [m for i, m in enumerate(paths.names) if len(set(counts[:, i])) > 1]
    assert {"vasti_r", "rect_fem_r", "gastroc_r"} <= set(switched)


def test_point_positions_are_the_active_points(model, traj):
    sk, paths, _ = model
    for k in (0, len(T) - 1):
        q, _ = q_v(sk, traj, k)
        active = paths.active_points(q)
        lengths = paths.lengths(q)
        every = paths.point_positions(q, all_points=True)
        for i, (path, pts) in enumerate(zip(paths.paths, paths.point_positions(q),
                                            strict=True)):
            assert pts.shape == (len(active[path.name]), 3)
            assert np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() == pytest.approx(
                lengths[i], rel=1e-12)
            assert every[i].shape == (len(path.points), 3)
            # the active points, in order, are among every point; the rest repeat them
            assert all(any(np.array_equal(p, e) for e in every[i]) for p in pts)
            assert np.linalg.norm(np.diff(every[i], axis=0), axis=1).sum() == pytest.approx(
                lengths[i], rel=1e-12)


def test_foot_arrows_are_the_sums_of_their_spheres(model, contacts, scene, traj):
    sk = model[0]
    assert set(scene.arrows) == set(FEET)
    loaded = set()
    for k in range(len(T)):
        q, v = q_v(sk, traj, k)
        state = sphere_contact_forces(sk, contacts, q, v)
        for name, idx in FEET.items():
            arrow = scene.arrows[name]
            np.testing.assert_allclose(arrow.F[k], A @ state.forces[idx].sum(axis=0),
                                       rtol=1e-12, atol=1e-9)
            if state.forces[idx, 1].sum() > 0.02 * scene.body_weight:
                loaded.add(name)
                P = state.points[idx] @ A.T  # centre of pressure between the contact points
                assert P[:, 0].min() - 1e-12 <= arrow.at[k, 0] <= P[:, 0].max() + 1e-12
                assert abs(arrow.at[k, 2] - scene.ground_height) < RADIUS
                # ... about which the normal forces have no moment (its definition)
                normal = np.maximum(state.forces[idx, 1], 0.0)
                np.testing.assert_allclose(normal @ (P - arrow.at[k])[:, :2], 0.0, atol=1e-9)
    assert loaded == set(FEET)  # each foot bears weight at some posture
    # the page shows an arrow exactly while its foot pushes up by more than 2 % body weight
    clips = replay.scene_replay(scene).animation().clips
    for name in FEET:
        shown = clips[f"/musclesim/{name}"].tracks["visible"].values
        F = scene.arrows[name].F
        want = (np.linalg.norm(F, axis=1) > 0.02 * scene.body_weight) & (F[:, 2] > 0)
        assert list(shown) == want.tolist()


def test_com_and_body_weight(model, scene, traj):
    sk = model[0]
    masses = [float(e.text) for e in etree.parse(str(MODEL)).iter("mass")
              if e.getparent().tag == "Body"]
    assert len(masses) == 12
    assert scene.body_weight == pytest.approx(sum(masses) * 9.80665, rel=1e-12)
    for k in range(len(T)):
        q, _ = q_v(sk, traj, k)
        np.testing.assert_allclose(scene.com[k], A @ np.asarray(sk.coupled().com(q)).ravel(),
                                   atol=1e-14)


def test_bones_end_at_the_child_joints_and_feet_stand_on_the_ground(model, contacts):
    sk = model[0]
    cm = sk.coupled()
    q0 = np.array([sk.coordinates[c].default for c in sk.coordinate_names])
    visuals = {(v.link, v.name): v for v in osim_replay.osim_visuals(sk, contacts)}

    def world(body, local):
        R, p = (np.asarray(x, float) for x in cm.frame_placement(q0, sk.body_frames[body]))
        return R @ local + p.reshape(3)

    for parent, child in (("femur_r", "tibia_r"), ("tibia_r", "talus_r"),
                          ("femur_l", "tibia_l"), ("calcn_l", "toes_l")):
        v = visuals[(parent, f"bone_{child}")]
        half = (v.geometry.height / 2 if hasattr(v.geometry, "height")
                else v.geometry.lengths[0] / 2)
        axis = [0.0, half, 0.0] if hasattr(v.geometry, "height") else [half, 0.0, 0.0]
        end = (v.offset @ [*axis, 1.0])[:3]
        np.testing.assert_allclose(world(parent, end), world(child, np.zeros(3)), atol=1e-12)
    assert {n for (link, n) in visuals if link == "torso"} == {"trunk", "head"}
    for c in contacts:  # the drawn spheres are the contacts
        v = visuals[(c.sphere.frame, f"contact_{c.name}")]
        assert v.geometry.radius == c.sphere.radius
        np.testing.assert_allclose(v.offset[:3, 3], c.sphere.location)
    # at the default pose the soles rest on the plane the contacts are against (y = 0)
    assert lowest_sphere(sk, contacts, q0) == pytest.approx(0.0, abs=2e-3)


def test_camera_frames_the_whole_motion(model, contacts, traj):
    sk, paths, muscles = model
    rep = osim_replay.osim_replay(sk, paths, contacts, traj, muscles=muscles, fps=20.0)
    sc, W, H = rep.scene, 600, 800
    for v in sc.visuals:
        ext = np.c_[v.extent, np.ones(len(v.extent))]
        pts = np.einsum("nij,kj->nki", sc.links[v.link], ext)[..., :3].reshape(-1, 3)
        uv = rep.camera.project(pts, W, H)
        assert (uv >= 0).all() and (uv[:, 0] <= W).all() and (uv[:, 1] <= H).all(), v.name
    # the subject faces +x: toes right of the heels on screen; the head above the feet
    k = 0
    toe = rep.camera.project(sc.links["toes_r"][k][:3, 3], W, H)[0]
    heel = rep.camera.project(sc.links["calcn_r"][k][:3, 3], W, H)[0]
    head = rep.camera.project(sc.links["torso"][k][:3, 3], W, H)[0]
    assert toe[0] > heel[0] and head[1] < heel[1]


def test_missing_activation_is_drawn_grey(model, scene):
    j = list(scene.muscles).index(GREY)
    assert np.isnan(scene.activation[:, j]).all()
    assert np.isfinite(np.delete(scene.activation, j, axis=1)).all()
    clips = replay.scene_replay(scene).animation().clips
    colours = np.asarray(clips[f"/musclesim/muscles/{GREY}/0/<object>"]
                         .tracks["material.color"].values)
    np.testing.assert_allclose(colours, np.tile(replay.UNKNOWN_RGB, (len(T), 1)))
    other = list(scene.muscles)[3]
    np.testing.assert_allclose(
        clips[f"/musclesim/muscles/{other}/0/<object>"].tracks["material.color"].values,
        replay.activation_color(scene.activation[:, 3], scene.a_min))
    # radius ∝ √F0 with the muscles' table, a_min its minimum_activation
    F0 = {m.name: m.max_isometric_force for m in model[2].muscles}
    r = {m: s.radius for m, s in scene.muscle_styles.items()}
    assert r["vasti_r"] / r["soleus_r"] == pytest.approx(np.sqrt(F0["vasti_r"] / F0["soleus_r"]))
    assert scene.a_min == pytest.approx(min(m.minimum_activation for m in model[2].muscles))


def test_html_is_self_contained_and_decodes(model, contacts, traj, scene, tmp_path):
    sk, paths, muscles = model
    out = osim_replay.write_osim_html(sk, paths, contacts, traj, tmp_path / "gait.html",
                                      muscles=muscles, fps=1.0 / STEP)
    text = out.read_text()
    viewer = replay._viewer_js()
    assert viewer in text
    rest = text.replace(viewer, "")
    assert "<script src" not in rest and "<link" not in rest and "http" not in rest
    assert "gait10dof18musc" in rest
    found = re.search(r"var commands = \[\n(.*?)\];", rest, re.S)
    assert found
    cmds = [umsgpack.unpackb(base64.b64decode(c.strip().strip('"')))
            for c in found.group(1).split(",\n")]
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    for v in scene.visuals:
        assert f"/musclesim/links/{v.link}/{v.name}" in objects
    assert {"/musclesim/ground", "/musclesim/com", "/musclesim/grf_calcn_r/shaft"} <= objects
    anim = cmds[-1]
    assert anim["type"] == "set_animation"
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    for body, M in scene.links.items():
        track = next(t for t in clips[f"/musclesim/links/{body}"]["tracks"]
                     if t["name"] == ".position")
        got = np.array([key["value"] for key in track["keys"]])
        np.testing.assert_allclose(got, M[:, :3, 3], rtol=1e-6, atol=1e-6)  # float32
    assert "/musclesim/muscles/vasti_r/0/<object>" in clips


def test_missing_coordinate_column_raises(model, contacts, traj):
    sk, paths, _ = model
    keep = [i for i, n in enumerate(traj.state_names) if n != "q/knee_angle_r"]
    bad = Trajectory(traj.t, traj.x[:, keep], traj.u, tuple(traj.state_names[i] for i in keep),
                     ())
    with pytest.raises(ModelFileError, match=r"'q/knee_angle_r'") as err:
        osim_replay.osim_frames(sk, paths, contacts, bad, step=STEP)
    assert "missing" in str(err.value) and "valid" in str(err.value)
    assert "pelvis_tx" in str(err.value)  # what would do: every coordinate
    # speeds are needed only for contact forces
    no_v = [i for i, n in enumerate(traj.state_names) if not n.startswith("qdot/")]
    slow = Trajectory(traj.t, traj.x[:, no_v], traj.u, tuple(traj.state_names[i] for i in no_v),
                      ())
    with pytest.raises(ModelFileError, match=r"'qdot/pelvis_tx'"):
        osim_replay.osim_frames(sk, paths, contacts, slow, step=STEP)
    plain = osim_replay.osim_frames(sk, paths, [], slow, step=STEP)
    assert plain.arrows == {}


def test_contact_on_an_unknown_body_raises(model, traj):
    sk, paths, _ = model
    with pytest.raises(ModelFileError, match=r"'foot_r'.*valid: pelvis"):
        osim_replay.osim_frames(sk, paths, [sphere("x", "foot_r", (0.0, 0.0, 0.0))], traj,
                                step=STEP)


def test_scene_checks_its_shapes(scene):
    with pytest.raises(ValueError, match="activation"):
        Scene(t=scene.t, links=scene.links, visuals=[], muscles=scene.muscles,
              activation=scene.activation[:, :3], muscle_styles=scene.muscle_styles, a_min=0.01,
              arrows={}, com=scene.com, body_weight=700.0, ground_height=0.0)
    with pytest.raises(ValueError, match="no muscle style"):
        Scene(t=scene.t, links=scene.links, visuals=[], muscles=scene.muscles,
              activation=scene.activation, muscle_styles={"x": MuscleStyle(0.0, 0.01)},
              a_min=0.01, arrows={}, com=scene.com, body_weight=700.0, ground_height=0.0)
