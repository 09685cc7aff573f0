"""DynamicJumperModel.osim's element classes, on a small synthetic model (:data:`MODEL`, made-up
numbers; the published file is not in the repository): what each of musclesim's readers does
with them, against OpenSim 4.6 where a number is computed (docs/dynamic-jumper-model.md).

The classes, as the published model uses them: a pelvis on a six-axis CustomJoint; a hip of
three rotations and Constant translations; a knee whose two translations are coordinates of
their own (clamped false) driven by CoordinateCouplerConstraints with an unnamed SimmSpline of
the knee angle (the published model's right knee; its left knee has the splines in the
SpatialTransform, as gait10dof18musc); a patella CustomJoint whose three coordinates are
coupled to the knee the same way; an ankle about a non-unit axis with constant rotations;
locked subtalar and mtp coordinates; a toes body whose inertia (0, 0, 0.001) is not a rigid
body's; Thelen2003Muscles with PathPoints, a ConditionalPathPoint and a MovingPathPoint
(SimmSplines of the knee angle, on the tibia); ForceSet ObjectGroups; a HuntCrossleyForce of a
ContactHalfSpace and two ContactSpheres; a CoordinateLimitForce.

Measured here: the skeleton's mass matrix and gravity forces 1.1e-16, COM 3.2e-16 and
accelerations under gravity (constraints enforced) 3.1e-13 relative; the muscle lengths
5.4e-16 relative and moment arms 4.6e-16 m against ``computeMomentArm``. OsimSystem refuses
the HuntCrossleyForce and the CoordinateLimitForce in one error; the importer's inventory
lists the HuntCrossleyForce once (not its ContactParameters).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange import load_osim
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import read_osim_hunt_crossley
from musclesim.exchange.osim_muscles import read_osim_muscles
from musclesim.exchange.osim_paths import read_osim_paths
from musclesim.exchange.osim_skeleton import read_osim_skeleton

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")
TOL = 1e-11


def _coord(name, default=0.0, lo=-2.0, hi=2.0, locked=False, clamped=False):
    return (f'<Coordinate name="{name}"><default_value>{default}</default_value>'
            f"<range>{lo} {hi}</range><clamped>{str(clamped).lower()}</clamped>"
            f"<locked>{str(locked).lower()}</locked></Coordinate>")


def _axis(tag, coord, axis, function=None):
    if coord is None:
        fn = '<Constant name="function"><value>0</value></Constant>'
    else:
        fn = function or ('<LinearFunction name="function"><coefficients> 1 0</coefficients>'
                          "</LinearFunction>")
    return (f'<TransformAxis name="{tag}"><coordinates>{coord or ""}</coordinates>'
            f"<axis>{axis}</axis>{fn}</TransformAxis>")


def _joint(name, parent, child, coords, axes, parent_offset="0 0 0"):
    tags = ["rotation1", "rotation2", "rotation3", "translation1", "translation2",
            "translation3"]
    return (f'<CustomJoint name="{name}"><socket_parent_frame>{name}_p</socket_parent_frame>'
            f"<socket_child_frame>{name}_c</socket_child_frame>"
            f"<coordinates>{''.join(coords)}</coordinates><frames>"
            f'<PhysicalOffsetFrame name="{name}_p"><socket_parent>{parent}</socket_parent>'
            f"<translation>{parent_offset}</translation><orientation>0 0 0</orientation>"
            f'</PhysicalOffsetFrame><PhysicalOffsetFrame name="{name}_c">'
            f"<socket_parent>{child}</socket_parent><translation>0 0 0</translation>"
            f"<orientation>0 0 0</orientation></PhysicalOffsetFrame></frames>"
            f"<SpatialTransform>{''.join(_axis(t, *a) for t, a in zip(tags, axes, strict=True))}"
            f"</SpatialTransform></CustomJoint>")


def _body(name, mass, com, inertia):
    return (f'<Body name="{name}"><mass>{mass}</mass><mass_center>{com}</mass_center>'
            f"<inertia>{inertia}</inertia></Body>")


def _spline(x, y):
    return f"<SimmSpline><x> {x}</x><y> {y}</y></SimmSpline>"


def _coupler(name, dependent, x, y):
    return (f'<CoordinateCouplerConstraint name="{name}"><isEnforced>true</isEnforced>'
            f"<coupled_coordinates_function>{_spline(x, y)}</coupled_coordinates_function>"
            f"<independent_coordinate_names>knee</independent_coordinate_names>"
            f"<dependent_coordinate_name>{dependent}</dependent_coordinate_name>"
            f"<scale_factor>1</scale_factor></CoordinateCouplerConstraint>")


def _point(kind, name, frame, loc=None, extra=""):
    inner = f"<socket_parent_frame>/bodyset/{frame}</socket_parent_frame>"
    if loc is not None:
        inner += f"<location>{loc}</location>"
    return f'<{kind} name="{name}">{inner}{extra}</{kind}>'


def _thelen(name, f0, lopt, lts, points):
    props = (f"<max_isometric_force>{f0}</max_isometric_force>"
             f"<optimal_fiber_length>{lopt}</optimal_fiber_length>"
             f"<tendon_slack_length>{lts}</tendon_slack_length>"
             "<pennation_angle_at_optimal>0.1</pennation_angle_at_optimal>"
             "<FmaxTendonStrain>0.033</FmaxTendonStrain><KshapeActive>0.5</KshapeActive>"
             "<KshapePassive>4</KshapePassive><Af>0.3</Af><Flen>1.8</Flen>"
             "<activation_time_constant>0.01</activation_time_constant>"
             "<deactivation_time_constant>0.04</deactivation_time_constant>")
    return (f'<Thelen2003Muscle name="{name}"><GeometryPath name="geometrypath"><PathPointSet>'
            f"<objects>{''.join(points)}</objects></PathPointSet><PathWrapSet><objects />"
            f"</PathWrapSet></GeometryPath>{props}</Thelen2003Muscle>")


KNEE_X = "-2.1 -1.4 -0.7 0 0.2 2.1"
LIN = '<LinearFunction name="function"><coefficients> 1 0</coefficients></LinearFunction>'
MOVING = ("<socket_x_coordinate>/jointset/knee/knee</socket_x_coordinate>"
          "<socket_y_coordinate>/jointset/knee/knee</socket_y_coordinate>"
          "<socket_z_coordinate>/jointset/knee/knee</socket_z_coordinate>"
          f"<x_location>{_spline(KNEE_X, '0.012 0.025 0.036 0.05 0.055 0.045')}</x_location>"
          f"<y_location>{_spline(KNEE_X, '0.024 0.026 0.025 0.021 0.018 -0.05')}</y_location>"
          f"<z_location>{_spline('-2.1 0.2', '0.002 0.002')}</z_location>")

MODEL = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="mini_jumper">
  <Ground name="ground" />
  <gravity>0 -9.80665 0</gravity>
  <BodySet><objects>
    {_body("pelvis", 11.0, "-0.07 0 0", "0.1 0.09 0.06 0 0 0")}
    {_body("femur", 9.0, "0 -0.17 0", "0.13 0.035 0.14 0 0 0")}
    {_body("tibia", 3.6, "0 -0.19 0", "0.05 0.005 0.051 0 0 0")}
    {_body("patella", 0.1, "0 0 0", "0.001 0.001 0.001 0 0 0")}
    {_body("talus", 0.1, "0 0 0", "0.001 0.001 0.001 0 0 0")}
    {_body("calcn", 1.25, "0.1 0.03 0", "0.001 0.004 0.004 0 0 0")}
    {_body("toes", 0.22, "0.035 0.006 -0.018", "0 0 0.001 0 0 0")}
  </objects></BodySet>
  <JointSet><objects>
    {_joint("ground_pelvis", "/ground", "/bodyset/pelvis",
            [_coord("tilt", -0.4, -1.6, 1.6, clamped=True), _coord("list"), _coord("rot"),
             _coord("tx", 0, -5, 5), _coord("ty", 0.7, -1, 2), _coord("tz", 0, -3, 3)],
            [("tilt", "0 0 1"), ("list", "1 0 0"), ("rot", "0 1 0"), ("tx", "1 0 0"),
             ("ty", "0 1 0"), ("tz", "0 0 1")])}
    {_joint("hip", "/bodyset/pelvis", "/bodyset/femur",
            [_coord("hip_flex", 1.3), _coord("hip_add", -0.1), _coord("hip_rot", 0.05)],
            [("hip_flex", "0 0 1"), ("hip_add", "1 0 0"), ("hip_rot", "0 1 0"),
             (None, "1 0 0"), (None, "0 1 0"), (None, "0 0 1")], "-0.07 -0.066 0.083")}
    {_joint("knee", "/bodyset/femur", "/bodyset/tibia",
            [_coord("knee", -1.4, -2.09, 0.17, clamped=True), _coord("tib_tx", 0.004, -5, 5),
             _coord("tib_ty", -0.41, -1, 2)],
            [("knee", "0 0 1"), (None, "0 1 0"), (None, "1 0 0"), ("tib_tx", "1 0 0"),
             ("tib_ty", "0 1 0"), (None, "0 0 1")])}
    {_joint("tib_pat", "/bodyset/tibia", "/bodyset/patella",
            [_coord("pat_angle", 0.17), _coord("pat_tx", 0.03, -5, 5),
             _coord("pat_ty", -0.02, -5, 5)],
            [("pat_angle", "0 0 1"), (None, "0 1 0"), (None, "1 0 0"), ("pat_tx", "1 0 0"),
             ("pat_ty", "0 1 0"), (None, "0 0 1")])}
    {_joint("ankle", "/bodyset/tibia", "/bodyset/talus", [_coord("ankle", 0.5, -1.5, 1.5)],
            [("ankle", "-0.105 -0.174 0.979"), (None, "0 1 0"), (None, "0.979 -0 0.105"),
             (None, "1 0 0"), (None, "0 1 0"), (None, "0 0 1")], "0 -0.43 0")}
    {_joint("subtalar", "/bodyset/talus", "/bodyset/calcn",
            [_coord("subtalar", 0.25, -1.5, 1.5, locked=True)],
            [("subtalar", "0.787 0.605 -0.121"), (None, "0 1 0"), (None, "-0.121 0 -0.787"),
             (None, "1 0 0"), (None, "0 1 0"), (None, "0 0 1")], "-0.049 -0.042 0.008")}
    {_joint("mtp", "/bodyset/calcn", "/bodyset/toes", [_coord("mtp", 0, -1, 1, locked=True)],
            [("mtp", "-0.581 0 0.814"), (None, "0 1 0"), (None, "0.814 -0 0.581"),
             (None, "1 0 0"), (None, "0 1 0"), (None, "0 0 1")], "0.179 -0.002 0.001")}
  </objects></JointSet>
  <ControllerSet name="controllerset"><objects /><groups /></ControllerSet>
  <ConstraintSet><objects>
    {_coupler("knee_tx", "tib_tx", KNEE_X, "-0.003 0.004 0.002 -0.003 -0.005 -0.005")}
    {_coupler("knee_ty", "tib_ty", KNEE_X, "-0.42 -0.405 -0.398 -0.396 -0.395 -0.396")}
    {_coupler("pat_tx", "pat_tx", KNEE_X, "0.017 0.032 0.043 0.05 0.05 0.05")}
    {_coupler("pat_ty", "pat_ty", KNEE_X, "-0.022 -0.02 -0.021 -0.023 -0.023 -0.023")}
    {_coupler("pat_angle", "pat_angle", KNEE_X, "0.31 0.306 0.27 -0.03 -0.28 -0.28")}
  </objects></ConstraintSet>
  <ForceSet><objects>
    {_thelen("glut", 1000, 0.14, 0.13, [
        _point("PathPoint", "glut-P1", "pelvis", "-0.12 0.06 0.07"),
        _point("PathPoint", "glut-P2", "pelvis", "-0.13 0.001 0.089"),
        _point("PathPoint", "glut-P3", "femur", "-0.045 -0.025 0.039")])}
    {_thelen("med_gas", 2500, 0.09, 0.36, [
        _point("PathPoint", "med_gas-P1", "femur", "-0.019 -0.393 -0.024"),
        _point("ConditionalPathPoint", "med_gas-P2", "femur", "-0.03 -0.402 -0.026",
               "<socket_coordinate>/jointset/knee/knee</socket_coordinate>"
               "<range>-0.785 0.17</range>"),
        _point("PathPoint", "med_gas-P3", "calcn", "0 0.031 -0.005")])}
    {_thelen("vas", 5000, 0.107, 0.116, [
        _point("PathPoint", "vas-P1", "femur", "0.029 -0.192 0.031"),
        _point("MovingPathPoint", "vas-P2", "tibia", None, MOVING)])}
    {_thelen("tib_ant", 3000, 0.098, 0.223, [
        _point("PathPoint", "tib_ant-P1", "tibia", "0.018 -0.162 0.012"),
        _point("PathPoint", "tib_ant-P2", "calcn", "0.117 0.018 -0.031"),
        _point("PathPoint", "tib_ant-P3", "toes", "0.02 0.004 -0.01")])}
    <HuntCrossleyForce name="foot">
      <HuntCrossleyForce::ContactParametersSet name="contact_parameters"><objects>
        <HuntCrossleyForce::ContactParameters>
          <geometry>platform heel toe</geometry><stiffness>100000000</stiffness>
          <dissipation>0.5</dissipation><static_friction>0.9</static_friction>
          <dynamic_friction>0.9</dynamic_friction><viscous_friction>0.6</viscous_friction>
        </HuntCrossleyForce::ContactParameters>
      </objects><groups /></HuntCrossleyForce::ContactParametersSet>
      <transition_velocity>0.1</transition_velocity>
    </HuntCrossleyForce>
    <CoordinateLimitForce name="KneeLimit"><coordinate>knee</coordinate>
      <upper_stiffness>20</upper_stiffness><upper_limit>0</upper_limit>
      <lower_stiffness>20</lower_stiffness><lower_limit>-120</lower_limit>
      <damping>0.25</damping><transition>10</transition></CoordinateLimitForce>
  </objects>
  <groups><ObjectGroup name="knee_ext"><members> vas</members></ObjectGroup></groups>
  </ForceSet>
  <MarkerSet name="markerset"><objects /><groups /></MarkerSet>
  <ContactGeometrySet><objects>
    <ContactHalfSpace name="platform"><socket_frame>/ground</socket_frame>
      <location>0 0 0</location><orientation>0 0 -1.570796326794897</orientation>
    </ContactHalfSpace>
    <ContactSphere name="heel"><socket_frame>/bodyset/calcn</socket_frame>
      <location>0 0 0.025</location><radius>0.01</radius></ContactSphere>
    <ContactSphere name="toe"><socket_frame>/bodyset/toes</socket_frame>
      <location>0.071 0.002 0.014</location><radius>0.01</radius></ContactSphere>
  </objects></ContactGeometrySet>
</Model>
</OpenSimDocument>
"""

DEPENDENT = {"tib_tx", "tib_ty", "pat_tx", "pat_ty", "pat_angle"}
LOCKED = {"subtalar": 0.25, "mtp": 0.0}


def rel(x, ref) -> float:
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("mini_jumper") / "mini_jumper.osim"
    path.write_text(MODEL, encoding="utf-8")
    return path


def test_skeleton_structure(model):
    sk = read_osim_skeleton(model)
    assert len(sk.mobility_names) == 18  # 6 + 3 + 3 + 3 + 1 + 1 + 1
    assert set(sk.mobility_names) - set(sk.coordinate_names) == DEPENDENT | set(LOCKED)
    assert {c: sk.coupled_coordinates[c][0] for c in DEPENDENT} == dict.fromkeys(DEPENDENT,
                                                                                  "knee")
    notes = " | ".join(sk.notes)
    assert "toes" in notes and "triangle inequality" in notes
    assert "3 contact geometries (ContactGeometrySet) ignored" in notes
    assert "subtalar = 0.25" in notes and "mtp = 0" in notes


@needs_opensim
def test_skeleton_against_opensim(model):
    """calcM, gravity at rest and COM in Simbody's mobilities at 4 postures (uniform in the
    coordinates' ranges; dependent and locked coordinates from the couplings)."""
    sk = read_osim_skeleton(model)
    tree, cm = sk.tree(), sk.coupled()
    rng = np.random.default_rng(5)
    qis = [np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names])
           for _ in range(4)]
    rows = [{"q": dict(zip(sk.mobility_names, sk.mobility_state(qi)[0].tolist(), strict=True)),
             "u": dict.fromkeys(sk.mobility_names, 0.0)} for qi in qis]
    ans = opensim_evaluate({"model": str(model), "skeleton": {"states": rows}})["skeleton"]
    u = [ans["u_index"][c] for c in sk.mobility_names]
    assert ans["total_mass"] == pytest.approx(cm.multibody.total_mass, rel=1e-15)
    M_err, g_err, com_err, a_err = [], [], [], []
    for qi, row in zip(qis, ans["states"], strict=True):
        q, _ = sk.mobility_state(qi)
        assert row["qerr"] < 1e-14
        M_err.append(rel(tree.crba(q), np.array(row["M"])[np.ix_(u, u)]))
        g_err.append(rel(tree.gravity(q), np.array(row["gravity"])[u]))
        com_err.append(rel(cm.com(qi), row["com"]))
        v0 = np.zeros(cm.nv)
        a = sk.mobility_acceleration(qi, v0, cm.aba(qi, v0))
        a_err.append(rel(a, [row["udot"][c] for c in sk.mobility_names]))
    print(f"mini jumper skeleton: M {max(M_err):.1e}, gravity {max(g_err):.1e}, "
          f"COM {max(com_err):.1e}, accelerations {max(a_err):.1e}")
    assert max(M_err + g_err + com_err + a_err) <= TOL


@needs_opensim
def test_paths_against_opensim(model):
    paths = read_osim_paths(model)
    sk = paths.skeleton
    assert {pt.kind for p in paths.paths for pt in p.points} == {
        "PathPoint", "ConditionalPathPoint", "MovingPathPoint"}
    rng = np.random.default_rng(6)
    qis = [np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names])
           for _ in range(4)]
    states = [dict(zip(sk.mobility_names, sk.mobility_state(qi)[0].tolist(), strict=True))
              for qi in qis]
    ans = opensim_evaluate({"model": str(model), "paths": {"states": states}})["paths"]
    assert ans["muscles"] == paths.names and set(ans["classes"]) == {"Thelen2003Muscle"}
    L_err, r_err = 0.0, 0.0
    for qi, row in zip(qis, ans["states"], strict=True):
        L = paths.lengths(qi)
        L_err = max(L_err, rel(L, [row["lengths"][n] for n in paths.names]))
        assert paths.active_points(qi) == row["points"]
        r = paths.moment_arms(qi)
        for m, n in enumerate(paths.names):
            for k, c in enumerate(sk.coordinate_names):
                r_err = max(r_err, abs(r[m, k] - row["moment_arms"][n][c]))
    print(f"mini jumper paths: lengths {L_err:.1e} rel, moment arms {r_err:.1e} m")
    assert L_err <= 1e-10 and r_err <= 1e-7


def test_muscles_and_contacts_are_read(model):
    muscles = read_osim_muscles(model)
    assert [m.name for m in muscles.muscles] == ["glut", "med_gas", "vas", "tib_ant"]
    assert {m.kind for m in muscles.muscles} == {"Thelen2003Muscle"}
    pairs = read_osim_hunt_crossley(model)
    assert [(p.half_space, p.sphere, p.body) for p in pairs] == [
        ("platform", "heel", "calcn"), ("platform", "toe", "toes")]
    assert pairs[0].plane.normal == pytest.approx((0, 1, 0), abs=1e-15)


def test_osim_system_models_the_jumpers_forces(model):
    """OsimSystem reads the jumper's HuntCrossleyForce and CoordinateLimitForce (their laws
    against OpenSim 4.6: tests/test_osim_system_jumper.py) instead of refusing them."""
    from musclesim.exchange.osim_system import OsimSystem

    system = OsimSystem(model)
    assert [lf.name for lf in system.limit_forces] == ["KneeLimit"]
    assert {c.name for c in system.hunt_crossley} == {"foot"}


def test_importer_inventory_lists_the_contact_force_once(model):
    """The importer (musclesim's native subset) names every unread component; the
    HuntCrossleyForce's ContactParameters are its properties, not components of their own."""
    with pytest.raises(ModelFileError) as err:
        load_osim(model)
    text = str(err.value)
    assert text.count("HuntCrossleyForce") == 1
    assert "ContactParameters" not in text and "__" not in text
    for tag in ("CustomJoint", "CoordinateCouplerConstraint", "Thelen2003Muscle",
                "ConditionalPathPoint", "MovingPathPoint", "CoordinateLimitForce",
                "ContactHalfSpace", "ContactSphere"):
        assert f"<{tag} " in text, tag
