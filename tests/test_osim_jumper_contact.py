"""OpenSim's non-smooth HuntCrossleyForce (what DynamicJumperModel.osim's feet use) against
OpenSim 4.6: :func:`~musclesim.exchange.osim_contact.read_osim_hunt_crossley`,
:func:`~musclesim.exchange.osim_contact.hunt_crossley_force` and
:func:`~musclesim.exchange.osim_contact.hunt_crossley_contact_forces`.

The model (:data:`MODEL`, synthetic): one body on a six-coordinate CustomJoint (three rotations
about non-aligned axes, three translations in ground), carrying two ContactSpheres (one on a
PhysicalOffsetFrame), against a tilted, offset ContactHalfSpace in ground, in one
HuntCrossleyForce with two ContactParameters of different materials (so the stiffness share
s1, the mixed dissipation and the harmonic friction means all matter). The states put the first
sphere at penetrations from 1e-5 to 4e-3 m, with slip speeds below, at and above the transition
velocity, approaching and separating (one fast enough that Simbody's f = f_H (1 + 1.5 c v_n) < 0,
where OpenSim 4.6 applies no force, friction included), without slip, and out of contact; the
second sphere touches or not as the pose makes it.

OpenSim answers (``jumper_hunt_crossley`` request of :mod:`musclesim.exchange.opensim_oracle`):
per geometry the force and torque (about its body's origin, in ground) that the force puts on
its body, and the generalised forces M (udot_on - udot_off). Measured: forces and torques
3.1e-14 of their largest component, generalised forces 2.8e-13 (M (udot_on - udot_off)
carries the round-off of two accelerations); asserted 1e-10.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import (
    HuntCrossleySurface,
    hunt_crossley_contact_forces,
    hunt_crossley_force,
    read_osim_hunt_crossley,
)
from musclesim.exchange.osim_skeleton import read_osim_skeleton
from musclesim.model.contact_sphere import GroundPlane

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")
TOL = 1e-10

_AXES = [("rx", "rotation1", "1 0.2 0"), ("ry", "rotation2", "0 1 0.3"),
         ("rz", "rotation3", "0.1 0 1"), ("tx", "translation1", "1 0 0"),
         ("ty", "translation2", "0 1 0"), ("tz", "translation3", "0 0 1")]
_COORDS = "".join(f'<Coordinate name="{c}"><default_value>0</default_value>'
                  f"<range>-10 10</range></Coordinate>" for c, _, _ in _AXES)
_TRANSFORM = "".join(f'<TransformAxis name="{t}"><coordinates>{c}</coordinates>'
                     f'<axis>{a}</axis><LinearFunction name="function"><coefficients> 1 0'
                     f"</coefficients></LinearFunction></TransformAxis>" for c, t, a in _AXES)

MODEL = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="hunt_crossley">
  <Ground name="ground" />
  <gravity>0 -9.80665 0</gravity>
  <BodySet><objects>
    <Body name="ball">
      <mass>2.5</mass><mass_center>0.01 -0.02 0.005</mass_center>
      <inertia>0.02 0.03 0.025 0.001 -0.002 0.0005</inertia>
      <components>
        <PhysicalOffsetFrame name="heel">
          <socket_parent>..</socket_parent>
          <translation>-0.04 -0.03 0.02</translation><orientation>0.3 -0.2 0.5</orientation>
        </PhysicalOffsetFrame>
      </components>
    </Body>
  </objects></BodySet>
  <JointSet><objects>
    <CustomJoint name="free">
      <socket_parent_frame>/ground</socket_parent_frame>
      <socket_child_frame>/bodyset/ball</socket_child_frame>
      <coordinates>{_COORDS}</coordinates>
      <SpatialTransform>{_TRANSFORM}</SpatialTransform>
    </CustomJoint>
  </objects></JointSet>
  <ForceSet><objects>
    <HuntCrossleyForce name="feet">
      <appliesForce>true</appliesForce>
      <HuntCrossleyForce::ContactParametersSet name="contact_parameters">
        <objects>
          <HuntCrossleyForce::ContactParameters>
            <geometry>floor</geometry>
            <stiffness>20000000</stiffness><dissipation>0.8</dissipation>
            <static_friction>0.7</static_friction><dynamic_friction>0.5</dynamic_friction>
            <viscous_friction>0.3</viscous_friction>
          </HuntCrossleyForce::ContactParameters>
          <HuntCrossleyForce::ContactParameters>
            <geometry>toe heel_ball</geometry>
            <stiffness>5000000</stiffness><dissipation>0.3</dissipation>
            <static_friction>0.9</static_friction><dynamic_friction>0.6</dynamic_friction>
            <viscous_friction>0.2</viscous_friction>
          </HuntCrossleyForce::ContactParameters>
        </objects>
        <groups />
      </HuntCrossleyForce::ContactParametersSet>
      <transition_velocity>0.05</transition_velocity>
    </HuntCrossleyForce>
  </objects></ForceSet>
  <ContactGeometrySet><objects>
    <ContactHalfSpace name="floor">
      <socket_frame>/ground</socket_frame>
      <location>0.01 0.02 -0.03</location><orientation>0.1 0.2 -1.4</orientation>
    </ContactHalfSpace>
    <ContactSphere name="toe">
      <socket_frame>/bodyset/ball</socket_frame>
      <location>0.05 -0.04 0.01</location><orientation>0 0 0</orientation>
      <radius>0.03</radius>
    </ContactSphere>
    <ContactSphere name="heel_ball">
      <socket_frame>/bodyset/ball/heel</socket_frame>
      <location>0.01 0.0 -0.02</location><orientation>0 0 0</orientation>
      <radius>0.02</radius>
    </ContactSphere>
  </objects></ContactGeometrySet>
</Model>
</OpenSimDocument>
"""

#: (penetration of the toe sphere [m], its slip speed [m/s], normal speed [m/s], spin
#: [rad/s]) per state: slip below / at / above v_tr = 0.05, approaching (+) and separating (-)
STATES = [(1e-3, 0.02, 0.3, 0.5), (2e-3, 0.05, -0.2, 0.0), (4e-3, 0.4, 0.8, 2.0),
          (1e-5, 1.5, -0.05, 1.0), (3e-3, 0.01, -2.5, 0.3), (2.5e-3, 0.0, 0.4, 0.0),
          (1.5e-3, 0.0, 0.0, 0.0), (-2e-3, 0.3, 0.5, 1.0)]


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    path = tmp_path_factory.mktemp("hunt_crossley") / "hunt_crossley.osim"
    path.write_text(MODEL, encoding="utf-8")
    sk = read_osim_skeleton(path)
    contacts = read_osim_hunt_crossley(path)
    rng = np.random.default_rng(11)
    toe = contacts[0]
    n = np.array(toe.plane.normal)
    cm = sk.coupled()
    frame = sk.body_frames["ball"]
    rot = [sk.coordinate_names.index(c) for c in ("rx", "ry", "rz")]
    trans = [sk.coordinate_names.index(c) for c in ("tx", "ty", "tz")]
    states = []
    for depth, slip, v_n, spin in STATES:
        qi = np.zeros(cm.nv)
        qi[rot] = rng.uniform(-0.6, 0.6, 3)
        R, p = (np.asarray(x, float).ravel() for x in cm.frame_placement(qi, frame))
        centre = R.reshape(3, 3) @ np.array(toe.location) + p
        t = rng.normal(size=3)
        t -= (t @ n) * n
        t /= np.linalg.norm(t)
        want = np.array(toe.plane.point) + (toe.radius - depth) * n + 0.05 * t
        qi[trans] = want - centre  # the translations are in ground
        # speeds: a spin about a random axis, then the translation rates that give the toe
        # sphere's centre the wanted normal and tangential velocity
        vi = np.zeros(cm.nv)
        axis = rng.normal(size=3)
        vi[rot] = spin * axis / np.linalg.norm(axis)
        J = np.asarray(cm.point_jacobian(qi, frame, np.array(toe.location)), float)
        target = -v_n * n + slip * t
        vi[trans] = target - J[:, rot] @ vi[rot]
        states.append((qi, vi))
    answer = None
    if HAS_OPENSIM:
        rows = [{"q": dict(zip(sk.coordinate_names, qi.tolist(), strict=True)),
                 "u": dict(zip(sk.coordinate_names, vi.tolist(), strict=True))}
                for qi, vi in states]
        answer = opensim_evaluate({"model": str(path),
                                   "jumper_hunt_crossley": {"states": rows}})
        answer = answer["jumper_hunt_crossley"]
    return {"path": path, "sk": sk, "contacts": contacts, "states": states, "answer": answer}


def test_reads_the_pairs_and_materials(case):
    contacts = case["contacts"]
    assert [(c.half_space, c.sphere, c.body) for c in contacts] == [
        ("floor", "toe", "ball"), ("floor", "heel_ball", "ball")]
    toe, heel = contacts
    assert toe.plane_material == HuntCrossleySurface(2e7, 0.8, 0.7, 0.5, 0.3)
    assert toe.sphere_material == HuntCrossleySurface(5e6, 0.3, 0.9, 0.6, 0.2)
    assert toe.transition_velocity == 0.05 and toe.radius == 0.03
    assert heel.radius == 0.02
    # the heel sphere's centre: through the offset frame (its orientation matters)
    assert not np.allclose(heel.location, (0.01, 0.0, -0.02))


@needs_opensim
def test_forces_and_torques_on_the_body(case):
    """Per state: the force and torque about the body origin (ground) of all pairs on the
    body = OpenSim's record values of each sphere geometry (its body's total); the floor's are
    minus those (its torque about the ground origin)."""
    sk, contacts, answer = case["sk"], case["contacts"], case["answer"]
    labels = answer["labels"]["feet"]
    assert len(labels) == 18  # 3 geometries × (force, torque) × xyz
    cm = sk.coupled()
    worst, touching = 0.0, 0
    for (qi, vi), row in zip(case["states"], answer["states"], strict=True):
        st = hunt_crossley_contact_forces(sk, contacts, qi, vi)
        _, origin = cm.frame_placement(qi, sk.body_frames["ball"])
        origin = np.asarray(origin, float).ravel()
        F = st.forces.sum(axis=0)
        T = sum(np.cross(P - origin, f) for P, f in zip(st.points, st.forces, strict=True))
        T_ground = sum(np.cross(P, f) for P, f in zip(st.points, st.forces, strict=True))
        rec = np.array(row["record"]["feet"]).reshape(3, 6)  # floor, toe, heel_ball
        mine = np.array([np.r_[-F, -T_ground], np.r_[F, T], np.r_[F, T]])
        scale = max(float(np.max(np.abs(rec))), 1e-300)
        worst = max(worst, float(np.max(np.abs(mine - rec))) / scale if rec.any() else 0.0)
        if not rec.any():
            assert not mine.any()
        touching += int(np.any(st.forces != 0))
    print(f"HuntCrossleyForce body forces and torques: max rel {worst:.1e}")
    assert touching == len(STATES) - 2  # out of contact; f < 0
    assert worst <= TOL


@needs_opensim
def test_generalised_forces(case):
    """tau = Σ J_Pᵀ F in the six coordinates = OpenSim's M (udot_on - udot_off)."""
    sk, contacts, answer = case["sk"], case["contacts"], case["answer"]
    u = [answer["u_index"][c] for c in sk.coordinate_names]
    worst = 0.0
    for (qi, vi), row in zip(case["states"], answer["states"], strict=True):
        tau = hunt_crossley_contact_forces(sk, contacts, qi, vi).tau
        ref = np.array(row["mass_udot"])[u]
        if np.max(np.abs(ref)) == 0:
            assert not tau.any()
            continue
        worst = max(worst, float(np.max(np.abs(tau - ref)) / np.max(np.abs(ref))))
    print(f"HuntCrossleyForce generalised forces: max rel {worst:.1e}")
    assert worst <= TOL


def test_force_law_by_hand():
    """One sphere of identical materials on z = 0: the Hertz force, the dissipation factor,
    Simbody's friction (peak mu_s at the transition velocity) and its sign when f < 0."""
    mat = HuntCrossleySurface(1e6, 0.5, 0.9, 0.6, 0.2)
    plane = GroundPlane()
    R, d = 0.02, 1e-3
    c = np.array([0.0, 0.0, R - d])
    k = (1e6 ** (2 / 3)) / 2
    f_h = 4 / 3 * k * d * np.sqrt(R * k * d)
    F, P = hunt_crossley_force(c, np.zeros(3), None, R, plane, mat, mat, 0.1)
    assert np.allclose(F, [0, 0, f_h], rtol=1e-14, atol=0)
    assert np.allclose(P, [0, 0, -d / 2], rtol=0, atol=1e-18)
    # sinking at 0.2 m/s, slipping at exactly v_tr along +x: friction -mu_s f along x
    F, _ = hunt_crossley_force(c, [0.1, 0, -0.2], None, R, plane, mat, mat, 0.1)
    f = f_h * (1 + 1.5 * 0.5 * 0.2)
    assert np.allclose(F, [-f * (0.9 + 0.2 * 0.1), 0, f], rtol=1e-14)
    # rising at 3 m/s (1 + 1.5 c v_n < 0): no force at all (OpenSim 4.6; the states of
    # the oracle tests include one)
    F, _ = hunt_crossley_force(c, [0.1, 0, 3.0], None, R, plane, mat, mat, 0.1)
    assert 1 - 1.5 * 0.5 * 3.0 < 0 and not F.any()
    # out of contact
    F, _ = hunt_crossley_force(c + [0, 0, 2 * d], [0, 0, -1], None, R, plane, mat, mat, 0.1)
    assert not F.any()


def test_other_geometry_raises(tmp_path):
    text = MODEL.replace('<ContactSphere name="toe">', '<ContactMesh name="toe">', 1)
    text = text.replace("<radius>0.03</radius>\n    </ContactSphere>",
                        "<filename>toe.obj</filename>\n    </ContactMesh>", 1)
    path = tmp_path / "mesh.osim"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelFileError, match="ContactMesh"):
        read_osim_hunt_crossley(path)
