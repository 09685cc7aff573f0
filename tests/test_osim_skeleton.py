"""musclesim.exchange.osim_skeleton (the body/joint tree of any .osim) against OpenSim 4.6.

Models: the two published ones of assets/opensim_models (gait10dof18musc: a planar pelvis
CustomJoint of linear functions, SimmSpline knee translations, WeldJoints; leg6dof9musc: the same
plus constant rotations, a non-unit ankle axis, MultiplierFunctions and a patella whose
CustomJoint turns and translates it by SimmSplines of its own coordinate, which a
CoordinateCouplerConstraint ties to the knee angle) and a hand-made file (:data:`HANDMADE`) with
every other joint type read (Free, Ball, Slider, Planar, Weld with offsets, a CustomJoint with
non-unit axes, a constant rotation between two moving ones, a PolynomialFunction in a
MultiplierFunction, a coordinate carried by no axis), two chained couplers (a SimmSpline with a
scale factor, then a linear one onto the spline-driven coordinate), a locked coordinate, a
ground offset frame and tilted gravity.

At 8 states per model (coordinates uniform in their ranges, zero speeds in half of them, N(0, 1)
speeds in the others; dependent coordinates and speeds from the couplings, so every state
satisfies OpenSim's constraints), OpenSim in a child process (every force switched off; see
:mod:`musclesim.exchange.opensim_oracle`'s ``skeleton`` request) gives:

- ``calcM`` in Simbody's mobilities (one per coordinate: the dependent and locked ones
  included) against :meth:`OsimSkeleton.tree`'s mass matrix; the mass matrix in the independent
  coordinates, M_i = Pᵀ M P with P = ∂u/∂v_i (what the constrained system's kinetic energy is),
  against :meth:`OsimSkeleton.coupled`'s;
- the gravity forces at rest (−``calcTreeEquivalentMobilityForces`` of the gravity body forces
  at zero speed), in the mobilities and projected (Pᵀ g); the same at the states' speeds (the
  tree's h(q, u));
- the whole-body COM (``calcMassCenterPosition``), every body's origin, rotation, angular and
  linear velocity in ground and its acceleration at zero udot (the velocity terms);
- every coordinate's acceleration under gravity with the constraints enforced
  (``realizeAcceleration``, ``getAccelerationValue``) against the coupled model's forward
  dynamics mapped to every coordinate (a = G a_i + Ġ v_i).

OpenSim's speeds u are the coordinates' rates except for Ball and Free joints, whose rotational
speeds are the angular velocity of the child frame in the parent frame: u = T(q) v,
M_u = T⁻ᵀ M T⁻¹, g_u = T⁻ᵀ g, h_u = T⁻ᵀ (h − M T⁻¹ Ṫ v), u̇ = T a + Ṫ v
(:meth:`OsimSkeleton.opensim_speed_matrix`). Errors are max |x − ref| / max |ref| per state
(the quantity's scale); measured: about 1e-15 (the accelerations up to ~3e-14), asserted
1e-11 (the brief's bound is 1e-8).

Two CustomJoint patterns that neither published model has are evaluated inconsistently by
OpenSim 4.6 itself (the last two tests, on one-body models; the reader notes both): a constant
rotation of no coordinate before a moving one (OpenSim's body velocities are not the
derivatives of its own positions: ~60 % off for a 0.5 rad constant, calcM ~55 %), and one
coordinate moving all three rotations (its velocity terms Ḣu are not the derivatives of its
own velocities: 12-36 %, accelerations at speed 0.4-2 %). musclesim's are, to 1e-10 (central
differences of OpenSim's positions and velocities, step 1e-5).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_skeleton import OsimSkeleton, read_osim_skeleton

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")

MODELS = Path(__file__).resolve().parents[1] / "assets" / "opensim_models"
TOL = 1e-11
N_STATES = 8

#: a hand-made model with every joint type and function read (module doc)
HANDMADE = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="handmade">
  <Ground name="ground">
    <components>
      <PhysicalOffsetFrame name="anchor">
        <socket_parent>..</socket_parent>
        <translation>0.1 1.2 -0.05</translation>
        <orientation>0.1 -0.2 0.3</orientation>
      </PhysicalOffsetFrame>
    </components>
  </Ground>
  <gravity>0.3 -9.7 0.2</gravity>
  <length_units>meters</length_units>
  <BodySet name="bodyset"><objects>
    <Body name="base"><mass>3.0</mass><mass_center>0.05 -0.1 0.02</mass_center>
      <inertia>0.05 0.04 0.03 0.002 -0.001 0.003</inertia>
      <attached_geometry><Mesh name="base_geom"><socket_frame>..</socket_frame>
        <mesh_file>base.vtp</mesh_file></Mesh></attached_geometry></Body>
    <Body name="arm"><mass>1.5</mass><mass_center>0.0 -0.2 0.01</mass_center>
      <inertia>0.02 0.005 0.021 0.001 0.0005 -0.0007</inertia></Body>
    <Body name="slider"><mass>0.8</mass><mass_center>0.03 0.0 0.0</mass_center>
      <inertia>0.003 0.004 0.005 0 0 0</inertia></Body>
    <Body name="plate"><mass>0.6</mass><mass_center>0.01 0.02 -0.01</mass_center>
      <inertia>0.002 0.003 0.0035 0.0001 0 0</inertia></Body>
    <Body name="hand"><mass>0.4</mass><mass_center>0.02 -0.03 0.0</mass_center>
      <inertia>0.001 0.0012 0.0011 0 0.0002 0</inertia></Body>
    <Body name="link"><mass>1.1</mass><mass_center>0.0 -0.15 0.03</mass_center>
      <inertia>0.011 0.004 0.012 0.0003 0 0.0002</inertia></Body>
    <Body name="follower"><mass>0.7</mass><mass_center>0.04 0.01 0.0</mass_center>
      <inertia>0.002 0.003 0.0025 0 0 0.0001</inertia></Body>
    <Body name="flap"><mass>0.3</mass><mass_center>0.0 0.05 0.02</mass_center>
      <inertia>0.0008 0.0007 0.0009 0 0 0</inertia></Body>
  </objects><groups /></BodySet>
  <JointSet name="jointset"><objects>
    <FreeJoint name="free">
      <socket_parent_frame>../../ground/anchor</socket_parent_frame>
      <socket_child_frame>base_offset</socket_child_frame>
      <coordinates>
        <Coordinate name="free_rx"><range>-1 1</range></Coordinate>
        <Coordinate name="free_ry"><range>-1 1</range></Coordinate>
        <Coordinate name="free_rz"><range>-2 2</range></Coordinate>
        <Coordinate name="free_tx"><range>-0.5 0.5</range></Coordinate>
        <Coordinate name="free_ty"><default_value>0.9</default_value><range>0.5 1.5</range>
        </Coordinate>
        <Coordinate name="free_tz"><range>-0.5 0.5</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="base_offset"><socket_parent>/bodyset/base</socket_parent>
          <translation>0.02 0.05 -0.01</translation><orientation>-0.2 0.1 0.05</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </FreeJoint>
    <BallJoint name="ball">
      <socket_parent_frame>base_ball</socket_parent_frame>
      <socket_child_frame>/bodyset/arm</socket_child_frame>
      <coordinates>
        <Coordinate name="ball_x"><range>-1 1</range></Coordinate>
        <Coordinate name="ball_y"><range>-1 1</range></Coordinate>
        <Coordinate name="ball_z"><range>-1.5 1.5</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="base_ball"><socket_parent>/bodyset/base</socket_parent>
          <translation>0.1 -0.2 0.05</translation><orientation>0.3 0 -0.1</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </BallJoint>
    <SliderJoint name="slide">
      <socket_parent_frame>arm_slot</socket_parent_frame>
      <socket_child_frame>slider_offset</socket_child_frame>
      <coordinates><Coordinate name="slide_x"><range>-0.2 0.3</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="arm_slot"><socket_parent>/bodyset/arm</socket_parent>
          <translation>0 -0.3 0</translation><orientation>0 0.4 0.7</orientation>
        </PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="slider_offset"><socket_parent>/bodyset/slider</socket_parent>
          <translation>0.01 0 0.02</translation><orientation>0.2 0 0</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </SliderJoint>
    <PlanarJoint name="planar">
      <socket_parent_frame>/bodyset/slider</socket_parent_frame>
      <socket_child_frame>plate_offset</socket_child_frame>
      <coordinates>
        <Coordinate name="planar_rz"><range>-1.5 1.5</range></Coordinate>
        <Coordinate name="planar_tx"><range>-0.1 0.1</range></Coordinate>
        <Coordinate name="planar_ty"><range>-0.1 0.1</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="plate_offset"><socket_parent>/bodyset/plate</socket_parent>
          <translation>0 0.03 0</translation><orientation>0 -0.3 0</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </PlanarJoint>
    <WeldJoint name="weld">
      <socket_parent_frame>plate_tip</socket_parent_frame>
      <socket_child_frame>hand_root</socket_child_frame>
      <frames>
        <PhysicalOffsetFrame name="plate_tip"><socket_parent>/bodyset/plate</socket_parent>
          <translation>0.05 0.02 0.01</translation><orientation>0.5 0.2 -0.4</orientation>
        </PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="hand_root"><socket_parent>/bodyset/hand</socket_parent>
          <translation>-0.01 0.04 0</translation><orientation>0 0.1 0.2</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </WeldJoint>
    <CustomJoint name="custom">
      <socket_parent_frame>base_side</socket_parent_frame>
      <socket_child_frame>link_offset</socket_child_frame>
      <coordinates>
        <Coordinate name="c1"><default_value>0.1</default_value><range>-1.2 1.0</range>
        </Coordinate>
        <Coordinate name="c2"><range>-3 3</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="base_side"><socket_parent>/bodyset/base</socket_parent>
          <translation>-0.1 0.05 0.12</translation><orientation>0 0.2 0</orientation>
        </PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="link_offset"><socket_parent>/bodyset/link</socket_parent>
          <translation>0 0.02 -0.01</translation><orientation>0.1 0 0.3</orientation>
        </PhysicalOffsetFrame>
      </frames>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>c1</coordinates><axis>1 1 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction>
        </TransformAxis>
        <TransformAxis name="rotation2"><coordinates>c2</coordinates><axis>0.3 -0.8 0.5</axis>
          <SimmSpline name="function"><x>-3 -1 0 0.5 1.5 3</x>
            <y>-0.6 -0.3 0.05 0.2 0.5 0.4</y></SimmSpline></TransformAxis>
        <TransformAxis name="rotation3"><coordinates></coordinates><axis>0 0 1</axis>
          <Constant name="function"><value>0.2</value></Constant></TransformAxis>
        <TransformAxis name="translation1"><coordinates>c1</coordinates><axis>1 0 0</axis>
          <MultiplierFunction name="function">
            <function><PolynomialFunction><coefficients>0.02 -0.01 0.03</coefficients>
            </PolynomialFunction></function>
            <scale>0.5</scale></MultiplierFunction></TransformAxis>
        <TransformAxis name="translation2"><coordinates>c2</coordinates><axis>0 1 0.2</axis>
          <LinearFunction name="function"><coefficients>0.05 0.01</coefficients>
          </LinearFunction></TransformAxis>
        <TransformAxis name="translation3"><coordinates></coordinates><axis>0 0 1</axis>
          <Constant name="function"><value>0.03</value></Constant></TransformAxis>
      </SpatialTransform>
    </CustomJoint>
    <PinJoint name="follow">
      <socket_parent_frame>link_tip</socket_parent_frame>
      <socket_child_frame>/bodyset/follower</socket_child_frame>
      <coordinates><Coordinate name="c3"><range>-2 2</range></Coordinate></coordinates>
      <frames>
        <PhysicalOffsetFrame name="link_tip"><socket_parent>/bodyset/link</socket_parent>
          <translation>0 -0.3 0</translation><orientation>0.4 -0.1 0</orientation>
        </PhysicalOffsetFrame>
      </frames>
    </PinJoint>
    <PinJoint name="locked_pin">
      <socket_parent_frame>/bodyset/link</socket_parent_frame>
      <socket_child_frame>/bodyset/flap</socket_child_frame>
      <coordinates><Coordinate name="c4"><default_value>0.4</default_value>
        <range>-1 1</range><locked>true</locked></Coordinate></coordinates>
    </PinJoint>
  </objects><groups /></JointSet>
  <ConstraintSet name="constraintset"><objects>
    <CoordinateCouplerConstraint name="follow_c1">
      <isEnforced>true</isEnforced>
      <coupled_coordinates_function><SimmSpline><x>-1.2 -0.5 0 0.6 1.0</x>
        <y>-0.8 -0.2 0.1 0.3 0.7</y></SimmSpline></coupled_coordinates_function>
      <independent_coordinate_names>c1</independent_coordinate_names>
      <dependent_coordinate_name>c3</dependent_coordinate_name>
      <scale_factor>1.5</scale_factor>
    </CoordinateCouplerConstraint>
    <CoordinateCouplerConstraint name="c2_c3">
      <coupled_coordinates_function><LinearFunction><coefficients>-0.7 0.1</coefficients>
        </LinearFunction></coupled_coordinates_function>
      <independent_coordinate_names>c3</independent_coordinate_names>
      <dependent_coordinate_name>c2</dependent_coordinate_name>
    </CoordinateCouplerConstraint>
  </objects><groups /></ConstraintSet>
  <ForceSet name="forceset"><objects>
    <CoordinateActuator name="push"><coordinate>free_tx</coordinate></CoordinateActuator>
  </objects><groups /></ForceSet>
</Model>
</OpenSimDocument>
"""


def rel(x, ref) -> float:
    """max |x − ref| over max |ref|."""
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def model_path(name: str, tmp: Path) -> Path:
    if name == "handmade":
        path = tmp / "handmade.osim"
        path.write_text(HANDMADE, encoding="utf-8")
        return path
    return MODELS / f"{name}.osim"


def random_states(sk: OsimSkeleton, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(q_i, v_i): independent coordinates uniform in their ranges; zero speeds in the even
    states, N(0, 1) in the odd ones."""
    rng = np.random.default_rng(seed)
    cm = sk.coupled()
    out = []
    for k in range(n):
        qi = np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names])
        vi = np.zeros(cm.nv) if k % 2 == 0 else rng.normal(size=cm.nv)
        out.append((qi, vi))
    return out


CASES = ["gait10dof18musc", "leg6dof9musc", "handmade"]


@pytest.fixture(scope="module", params=CASES)
def case(request, tmp_path_factory) -> dict:
    """The skeleton, its states and OpenSim's answer at them."""
    if not HAS_OPENSIM:
        pytest.skip("opensim is not installed")
    name = request.param
    path = model_path(name, tmp_path_factory.mktemp(name))
    sk = read_osim_skeleton(path)
    states = random_states(sk, N_STATES, seed=20 + CASES.index(name))
    rows = []
    for qi, vi in states:
        q, v = sk.mobility_state(qi, vi)
        u = sk.opensim_speed_matrix(q) @ v
        rows.append({"q": dict(zip(sk.mobility_names, q.tolist(), strict=True)),
                     "u": dict(zip(sk.mobility_names, u.tolist(), strict=True))})
    answer = opensim_evaluate({"model": str(path), "skeleton": {"states": rows}})["skeleton"]
    return {"name": name, "sk": sk, "states": states, "answer": answer,
            "u": [answer["u_index"][c] for c in sk.mobility_names]}


def _per_state(case):
    """(q_i, v_i, q, v, T, OpenSim's row) per state (q, v: every coordinate)."""
    sk = case["sk"]
    for (qi, vi), row in zip(case["states"], case["answer"]["states"], strict=True):
        q, v = sk.mobility_state(qi, vi)
        yield qi, vi, q, v, sk.opensim_speed_matrix(q), row


def _report(case, what: str, errors: list[float]) -> None:
    worst = max(errors)
    print(f"{case['name']}: {what} {worst:.1e}")
    assert worst <= TOL, f"{case['name']}: {what}: relative error {worst:.3g} > {TOL:g}"


def _P(sk: OsimSkeleton, qi, T) -> np.ndarray:
    """∂u/∂v_i: OpenSim's speeds from the independent velocities (T G, G's coordinate rows)."""
    G = np.asarray(sk.coupled().coupling_jacobian(qi), float)[sk.mobility_index()]
    return T @ G


@needs_opensim
def test_states_satisfy_the_constraints(case):
    """Every state sent satisfies OpenSim's constraints (couplers, locks): what it read back
    is what was set, and its constraint errors are round-off."""
    sk = case["sk"]
    for *_, q, _, _, row in _per_state(case):
        assert np.allclose([row["q"][c] for c in sk.mobility_names], q, rtol=0, atol=1e-15)
        assert row["qerr"] < 1e-14 and row["uerr"] < 1e-13, (row["qerr"], row["uerr"])
    assert case["answer"]["nu"] == len(sk.mobility_names)
    assert sorted(case["answer"]["coordinates"]) == sorted(sk.mobility_names)
    assert sorted(case["answer"]["bodies"]) == sorted(sk.body_frames)


@needs_opensim
def test_total_mass(case):
    sk = case["sk"]
    assert sk.coupled().multibody.total_mass == pytest.approx(case["answer"]["total_mass"],
                                                              rel=1e-15)


@needs_opensim
def test_mass_matrix(case):
    """calcM (every mobility) = the tree's M; Pᵀ calcM P = the coupled model's M_i."""
    sk, u = case["sk"], case["u"]
    tree, cm = sk.tree(), sk.coupled()
    errs, reduced = [], []
    for qi, _, q, _, T, row in _per_state(case):
        M_os = np.array(row["M"])[np.ix_(u, u)]
        Ti = np.linalg.inv(T)
        errs.append(rel(Ti.T @ tree.crba(q) @ Ti, M_os))
        P = _P(sk, qi, T)
        reduced.append(rel(cm.crba(qi), P.T @ M_os @ P))
    _report(case, "calcM in the mobilities", errs)
    _report(case, "M_i = P^T calcM P", reduced)


@needs_opensim
def test_gravity_and_tree_forces(case):
    """The generalized gravity at rest (mobilities, and projected on the independent
    coordinates), and the tree's h(q, u) at the states' speeds."""
    sk, u = case["sk"], case["u"]
    tree, cm = sk.tree(), sk.coupled()
    g_err, gi_err, h_err = [], [], []
    for qi, _, q, v, T, row in _per_state(case):
        Ti = np.linalg.inv(T)
        g_os = np.array(row["gravity"])[u]
        g_err.append(rel(Ti.T @ tree.gravity(q), g_os))
        gi_err.append(rel(cm.gravity(qi), _P(sk, qi, T).T @ g_os))
        h = tree.nonlinear_effects(q, v)
        bias = sk.opensim_speed_bias(q, v)
        h_u = Ti.T @ (h - tree.crba(q) @ Ti @ bias)
        h_err.append(rel(h_u, np.array(row["tree_forces"])[u]))
    _report(case, "gravity at rest (mobilities)", g_err)
    _report(case, "gravity at rest (independent, P^T g)", gi_err)
    _report(case, "tree h(q, u)", h_err)


def body_motion(sk: OsimSkeleton) -> ca.Function:
    """(q, v, a) of :meth:`OsimSkeleton.tree` -> per body (in ``sk.body_frames`` order) its
    angular velocity ω, origin velocity, angular acceleration and origin acceleration in
    ground, by casadi's derivatives of the frame placements (ω = vee(Ṙ Rᵀ))."""
    tree = sk.tree()
    q, v, a = (ca.SX.sym(n, tree.nq) for n in "qva")
    out = []
    for frame in sk.body_frames.values():
        R, p = tree.frame_placement(q, frame)
        Rdot = ca.reshape(ca.jacobian(ca.vec(R), q) @ v, 3, 3)
        W = Rdot @ R.T
        w = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
        pdot = ca.jacobian(p, q) @ v
        for x in (w, pdot):
            out.append(x)
        for x in (w, pdot):
            out.append(ca.jacobian(x, q) @ v + ca.jacobian(x, v) @ a)
    return ca.Function("body_motion", [q, v, a], [ca.horzcat(*out)])


@needs_opensim
def test_body_kinematics(case):
    """The COM; every body's origin, rotation, angular and linear velocity in ground and its
    acceleration at zero OpenSim udot (calcBodyAccelerationFromUDot: the velocity terms,
    a = -T⁻¹ Ṫ v here)."""
    sk = case["sk"]
    cm = sk.coupled()
    motion = body_motion(sk)
    com, origin, rotation, velocity, bias = [], [], [], [], []
    for qi, vi, q, v, T, row in _per_state(case):
        com.append(rel(cm.com(qi), row["com"]))
        a = -np.linalg.solve(T, sk.opensim_speed_bias(q, v))
        mine = np.array(motion(q, v, a)).reshape(3, -1, order="F")
        for body, frame in sk.body_frames.items():
            R, p = cm.frame_placement(qi, frame)
            origin.append(float(np.max(np.abs(p - np.array(row["origins"][body])))))
            rotation.append(float(np.max(np.abs(R - np.array(row["rotations"][body])))))
        # all bodies at once (the pelvis of a planar model has no velocity terms)
        bodies = list(sk.body_frames)
        V = np.array([row["velocities"][b] for b in bodies])  # body, (ω, v), xyz
        A = np.array([row["bias_accelerations"][b] for b in bodies])
        mine_V = np.stack([mine[:, 4 * k:4 * k + 2].T for k in range(len(bodies))])
        mine_A = np.stack([mine[:, 4 * k + 2:4 * k + 4].T for k in range(len(bodies))])
        if vi.any():
            velocity.append(rel(mine_V, V))
            bias.append(rel(mine_A, A))
        else:
            assert not V.any() and not A.any() and not mine_V.any() and not mine_A.any()
    _report(case, "COM", com)
    _report(case, "body origins in ground (abs, m)", origin)
    _report(case, "body rotations in ground (abs)", rotation)
    _report(case, "body velocities", velocity)
    _report(case, "body accelerations at zero udot", bias)


@needs_opensim
def test_accelerations_under_gravity(case):
    """Every coordinate's acceleration under gravity, the constraints enforced: OpenSim's
    (realizeAcceleration) = the coupled model's forward dynamics, a = G a_i + Ġ v_i."""
    sk = case["sk"]
    cm = sk.coupled()
    rest, moving = [], []
    for qi, vi, q, v, T, row in _per_state(case):
        a = sk.mobility_acceleration(qi, vi, cm.aba(qi, vi))
        udot = T @ a + sk.opensim_speed_bias(q, v)
        err = rel(udot, [row["udot"][c] for c in sk.mobility_names])
        (moving if vi.any() else rest).append(err)
    assert rest and moving
    _report(case, "accelerations at rest", rest)
    _report(case, "accelerations at speed", moving)


# --- what is read -------------------------------------------------------------------------------


def test_gait10dof18musc_structure():
    sk = read_osim_skeleton(MODELS / "gait10dof18musc.osim")
    assert sk.coordinate_names == sk.mobility_names
    assert set(sk.coordinate_names) == {
        "pelvis_tilt", "pelvis_tx", "pelvis_ty", "hip_flexion_r", "knee_angle_r",
        "ankle_angle_r", "hip_flexion_l", "knee_angle_l", "ankle_angle_l", "lumbar_extension"}
    # the knee translations: SimmSplines of the knee angle
    deps = {c.dependent: (c.independent, type(c.function).__name__) for c in sk.couplings}
    assert deps == {f"knee_{s}/translation{k}": (f"knee_angle_{s}", "SimmSpline")
                    for s in "rl" for k in (1, 2)}
    assert sk.locked == {} and sk.coupled_coordinates == {}
    assert len(sk.body_frames) == 12 and sk.model.nq == 14
    # the welded calcaneus and toes ride on the ankle's joint
    ankle = sk.model.getJointId("ankle_angle_r")
    for body in ("talus_r", "calcn_r", "toes_r"):
        assert sk.model.frames[sk.model.getFrameId(body)].parentJoint == ankle
    assert any("display geometry" in n for n in sk.notes)
    assert np.array_equal(sk.gravity, [0.0, -9.80665, 0.0])


def test_leg6dof9musc_structure():
    sk = read_osim_skeleton(MODELS / "leg6dof9musc.osim")
    assert "knee_angle_pat_r" in sk.mobility_names
    assert "knee_angle_pat_r" not in sk.coordinate_names
    ind, f = sk.coupled_coordinates["knee_angle_pat_r"]
    assert ind == "knee_angle_r" and f.evaluate(0.3) == (0.3, 1.0, 0.0)
    # the patella's splines are composed onto the knee angle
    on_knee = [c.dependent for c in sk.couplings if c.independent == "knee_angle_r"]
    assert set(on_knee) == {"knee_angle_pat_r", "knee_r/translation1", "knee_r/translation2",
                            "tib_pat_r/rotation1", "tib_pat_r/translation1",
                            "tib_pat_r/translation2"}
    assert any("toes_r" in n and "triangle" in n for n in sk.notes)
    assert any("knee_angle_pat_r" in n and "leaf" in n for n in sk.notes)


def test_handmade_structure(tmp_path):
    sk = read_osim_skeleton(model_path("handmade", tmp_path))
    assert sk.locked == {"c4": 0.4}
    assert set(sk.mobility_names) - set(sk.coordinate_names) == {"c2", "c3", "c4"}
    assert sk.angular_velocity_coordinates == [("free_rx", "free_ry", "free_rz"),
                                               ("ball_x", "ball_y", "ball_z")]
    # the chain: translations in F first, then rotations in OpenSim's order
    names = list(sk.model.names)
    assert names.index("free_tz") < names.index("free_rx")
    assert names.index("custom/translation1") < names.index("c1") < names.index(
        "custom/rotation2")
    assert sk.model.getFrameId("hand") < len(sk.model.frames)
    assert sk.model.frames[sk.model.getFrameId("hand")].parentJoint == \
        sk.model.getJointId("planar_rz")
    assert any("1 force" in n for n in sk.notes)
    assert np.array_equal(sk.gravity, [0.3, -9.7, 0.2])


def test_symbolic_equals_numeric(tmp_path):
    """The coupling functions (composed splines, polynomials, scaled ones) evaluate on casadi
    symbols: the coupled model's casadi forward dynamics equals its numpy one."""
    sk = read_osim_skeleton(model_path("handmade", tmp_path))
    cm = sk.coupled()
    f = cm.casadi_function("aba")
    jac = cm.casadi_function("coupling_jacobian")
    q = ca.SX.sym("q", cm.nq)
    phi = ca.Function("phi", [q], [ca.jacobian(cm.configuration(q), q)])
    for qi, vi in random_states(sk, 3, seed=5):
        tau = np.linspace(-1.0, 1.0, cm.nv)
        assert rel(np.array(f(qi, vi, tau)).ravel(), cm.aba(qi, vi, tau)) < 1e-12
        assert rel(np.array(jac(qi)), cm.coupling_jacobian(qi)) < 1e-14
        # G is the Jacobian of φ (every joint here has nq = nv = 1)
        assert rel(np.array(phi(qi)), cm.coupling_jacobian(qi)) < 1e-14


# --- what is refused ----------------------------------------------------------------------------


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    assert old in HANDMADE, old
    path = tmp_path / "edited.osim"
    path.write_text(HANDMADE.replace(old, new, 1), encoding="utf-8")
    return path


def _renamed(tmp_path: Path, tag: str, name: str, new: str) -> Path:
    """HANDMADE with the element <tag name=name> renamed <new> (its closing tag too)."""
    start = HANDMADE.index(f'<{tag} name="{name}">')
    end = HANDMADE.index(f"</{tag}>", start)
    text = (HANDMADE[:start] + f'<{new} name="{name}">'
            + HANDMADE[start + len(f'<{tag} name="{name}">'):end] + f"</{new}>"
            + HANDMADE[end + len(f"</{tag}>"):])
    path = tmp_path / "renamed.osim"
    path.write_text(text, encoding="utf-8")
    return path


def _line_of(text: str) -> int:
    return HANDMADE.splitlines().index(next(ln for ln in HANDMADE.splitlines()
                                            if text in ln)) + 1


@pytest.mark.parametrize("tag, name, new, valid", [
    ("PinJoint", "follow", "UniversalJoint", "CustomJoint, PinJoint, SliderJoint"),
    ("PinJoint", "follow", "GimbalJoint", "CustomJoint, PinJoint, SliderJoint"),
    ("SimmSpline", "function", "GCVSpline", "Constant, LinearFunction, SimmSpline"),
    ("CoordinateCouplerConstraint", "c2_c3", "WeldConstraint", "CoordinateCouplerConstraint"),
    ("Body", "flap", "Marker", "Body"),
])
def test_unsupported_classes_raise(tmp_path, tag, name, new, valid):
    """Another class where a joint, function, constraint or body is read: the error names the
    element, its line and the classes read."""
    with pytest.raises(ModelFileError) as info:
        read_osim_skeleton(_renamed(tmp_path, tag, name, new))
    msg = str(info.value)
    assert f"<{new} name='{name}'>" in msg and valid in msg, msg
    assert info.value.row == _line_of(f'<{tag} name="{name}">'), msg
    assert f"row {info.value.row}" in msg


@pytest.mark.parametrize("old, new, element, valid", [
    ('<socket_child_frame>/bodyset/follower</socket_child_frame>',
     '<socket_child_frame>/bodyset/follower</socket_child_frame><reverse>true</reverse>',
     "PinJoint name='follow'", "reverse = false"),
    ('<Coordinate name="c3">', '<Coordinate name="c3"><prescribed>true</prescribed>',
     "Coordinate name='c3'", "free or locked"),
    ('<socket_child_frame>/bodyset/flap</socket_child_frame>',
     '<socket_child_frame>/bodyset/follower</socket_child_frame>', "closing a loop",
     "a tree of joints"),
    ('<axis>0.3 -0.8 0.5</axis>', '<axis>2 2 0</axis>', "collinear rotation axes",
     "independent axes"),
    ('<TransformAxis name="translation2"><coordinates>c2</coordinates>',
     '<TransformAxis name="translation2"><coordinates>c2 c1</coordinates>',
     "with 2 coordinates", "at most one coordinate"),
])
def test_unsupported_elements_raise(tmp_path, old, new, element, valid):
    """Each names the element, its line and what is read."""
    path = _edited(tmp_path, old, new)
    with pytest.raises(ModelFileError) as info:
        read_osim_skeleton(path)
    msg = str(info.value)
    assert element in msg and valid in msg, msg
    assert info.value.row is not None and f"row {info.value.row}" in msg, msg


def test_not_an_opensim_4_file(tmp_path):
    path = tmp_path / "old.osim"
    path.write_text('<?xml version="1.0"?>\n<OpenSimDocument Version="30000"><Model/>'
                    "</OpenSimDocument>", encoding="utf-8")
    with pytest.raises(ModelFileError, match="OpenSim 4"):
        read_osim_skeleton(path)


# --- two CustomJoint patterns OpenSim 4.6 evaluates inconsistently --------------------------------

TINY = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="tiny">
  <gravity>0 -9.80665 0</gravity>
  <BodySet name="bodyset"><objects>
    <Body name="b"><mass>2.0</mass><mass_center>0.1 -0.3 0.05</mass_center>
      <inertia>0.05 0.03 0.04 0.004 -0.002 0.003</inertia></Body>
  </objects><groups /></BodySet>
  <JointSet name="jointset"><objects>
    <CustomJoint name="cj">
      <socket_parent_frame>ground_offset</socket_parent_frame>
      <socket_child_frame>b_offset</socket_child_frame>
      <coordinates>{coordinates}</coordinates>
      <frames>
        <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent>
          <translation>0 1 0</translation><orientation>0.2 0 0.1</orientation>
        </PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="b_offset"><socket_parent>/bodyset/b</socket_parent>
          <translation>0.05 0.1 0</translation><orientation>0 0.3 0</orientation>
        </PhysicalOffsetFrame>
      </frames>
      <SpatialTransform>{rotations}
        <TransformAxis name="translation1"><axis>1 0 0</axis></TransformAxis>
        <TransformAxis name="translation2"><axis>0 1 0</axis></TransformAxis>
        <TransformAxis name="translation3"><axis>0 0 1</axis></TransformAxis>
      </SpatialTransform>
    </CustomJoint>
  </objects><groups /></JointSet>
</Model>
</OpenSimDocument>
"""

#: rotation1 about x by a, a constant 0.5 about z, then rotation3 about y by b
CONSTANT_BETWEEN = TINY.format(
    coordinates='<Coordinate name="a"><range>-1 1</range></Coordinate>'
                '<Coordinate name="b"><range>-1 1</range></Coordinate>',
    rotations="""
        <TransformAxis name="rotation1"><coordinates>a</coordinates><axis>1 0 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction>
        </TransformAxis>
        <TransformAxis name="rotation2"><axis>0 0 1</axis>
          <Constant name="function"><value>0.5</value></Constant></TransformAxis>
        <TransformAxis name="rotation3"><coordinates>b</coordinates><axis>0 1 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction>
        </TransformAxis>""")

#: one coordinate k turning about z, and about x and y by functions of k (a knee whose
#: secondary rotations follow its flexion)
ONE_COORDINATE_THREE_ROTATIONS = TINY.format(
    coordinates='<Coordinate name="k"><range>-1.2 0.8</range></Coordinate>',
    rotations="""
        <TransformAxis name="rotation1"><coordinates>k</coordinates><axis>0 0 1</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction>
        </TransformAxis>
        <TransformAxis name="rotation2"><coordinates>k</coordinates><axis>1 0 0</axis>
          <SimmSpline name="function"><x>-1.5 -0.5 0.3 1.2</x><y>0.3 -0.2 0.4 0.1</y>
          </SimmSpline></TransformAxis>
        <TransformAxis name="rotation3"><coordinates>k</coordinates><axis>0 1 0</axis>
          <LinearFunction name="function"><coefficients>0.5 0</coefficients></LinearFunction>
        </TransformAxis>""")

H = 1e-5  # central differences: truncation ~1e-10, round-off ~1e-11


def _fd_case(tmp_path: Path, text: str, name: str) -> dict:
    """The tiny model's skeleton, 3 states with speeds and OpenSim at each q and q ± H v
    (u = v: no Ball/Free joint; every coordinate independent)."""
    path = tmp_path / f"{name}.osim"
    path.write_text(text, encoding="utf-8")
    sk = read_osim_skeleton(path)
    assert sk.coordinate_names == sk.mobility_names
    rng = np.random.default_rng(7)
    states = [(np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names]),
               rng.normal(size=len(sk.coordinate_names))) for _ in range(3)]
    rows = []
    for q, v in states:
        for x in (q, q + H * v, q - H * v):
            rows.append({"q": dict(zip(sk.mobility_names, x.tolist(), strict=True)),
                         "u": dict(zip(sk.mobility_names, v.tolist(), strict=True))})
    answer = opensim_evaluate({"model": str(path), "skeleton": {"states": rows}})["skeleton"]
    got = answer["states"]
    return {"sk": sk, "states": states, "at": got[0::3], "plus": got[1::3],
            "minus": got[2::3], "u": [answer["u_index"][c] for c in sk.mobility_names]}


def _vee(W: np.ndarray) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@needs_opensim
def test_opensim_4_6_ignores_a_constant_rotation_in_its_velocities(tmp_path):
    """A constant rotation of no coordinate between two moving ones: OpenSim's positions are
    this model's (1e-16), but its body velocities are not the derivatives of its own positions
    (central differences of OpenSim's positions along q + t v), which this model's are; so
    its calcM differs too. The reader notes the pattern."""
    c = _fd_case(tmp_path, CONSTANT_BETWEEN, "constant_between")
    sk = c["sk"]
    assert any("constant rotation2" in n and "4.6" in n for n in sk.notes)
    motion = body_motion(sk)
    mine_err, osim_err, M_err, pos_err = [], [], [], []
    for (q, v), at, plus, minus in zip(c["states"], c["at"], c["plus"], c["minus"],
                                       strict=True):
        R, p = sk.tree().frame_placement(q, "b")
        pos_err.append(max(float(np.max(np.abs(p - np.array(at["origins"]["b"])))),
                           float(np.max(np.abs(R - np.array(at["rotations"]["b"]))))))
        Rdot = (np.array(plus["rotations"]["b"]) - np.array(minus["rotations"]["b"])) / (2 * H)
        pdot = (np.array(plus["origins"]["b"]) - np.array(minus["origins"]["b"])) / (2 * H)
        fd = np.concatenate([_vee(Rdot @ np.array(at["rotations"]["b"]).T), pdot])
        mine = np.array(motion(q, v, np.zeros_like(v)))[:, :2].T.ravel()
        mine_err.append(rel(mine, fd))
        osim_err.append(rel(np.concatenate(at["velocities"]["b"]), fd))
        M_os = np.array(at["M"])[np.ix_(c["u"], c["u"])]
        M_err.append(rel(sk.tree().crba(q), M_os))
    print(f"positions {max(pos_err):.1e}; velocities vs central differences of OpenSim's "
          f"positions: these {max(mine_err):.1e}, OpenSim's {min(osim_err):.1e}.."
          f"{max(osim_err):.1e}; calcM {min(M_err):.1e}..{max(M_err):.1e}")
    assert max(pos_err) < 1e-14
    assert max(mine_err) < 1e-8
    assert min(osim_err) > 1e-3 and min(M_err) > 1e-4


@needs_opensim
def test_opensim_4_6_velocity_terms_of_one_coordinate_turning_three_axes(tmp_path):
    """One coordinate moving all three rotations: OpenSim's positions, velocities and mass
    matrix are this model's, but its body accelerations at zero udot (the velocity terms
    Ḣu) are not the derivatives of its own body velocities along q + t u (u constant), which
    this model's are; so its accelerations at speed differ (at rest they agree)."""
    c = _fd_case(tmp_path, ONE_COORDINATE_THREE_ROTATIONS, "one_coordinate")
    sk = c["sk"]
    assert any("velocity-product" in n and "4.6" in n for n in sk.notes)
    motion = body_motion(sk)
    tree = sk.tree()
    vel_err, M_err, mine_err, osim_err, udot_err, rest_err = [], [], [], [], [], []
    for (q, v), at, plus, minus in zip(c["states"], c["at"], c["plus"], c["minus"],
                                       strict=True):
        mine = np.array(motion(q, v, np.zeros_like(v))).T  # ω, v, α, a (rows)
        vel_err.append(rel(mine[:2].ravel(), np.concatenate(at["velocities"]["b"])))
        M_err.append(rel(tree.crba(q), np.array(at["M"])))
        fd = (np.concatenate(plus["velocities"]["b"])
              - np.concatenate(minus["velocities"]["b"])) / (2 * H)
        mine_err.append(rel(mine[2:].ravel(), fd))
        osim_err.append(rel(np.concatenate(at["bias_accelerations"]["b"]), fd))
        udot_err.append(rel(tree.aba(q, v), [at["udot"][n] for n in sk.mobility_names]))
        rest_err.append(rel(tree.aba(q, 0 * v), -np.linalg.solve(
            np.array(at["M"]), np.array(at["gravity"]))))
    print(f"velocities {max(vel_err):.1e}, calcM {max(M_err):.1e}; accelerations at zero "
          f"udot vs central differences of OpenSim's velocities: these {max(mine_err):.1e}, "
          f"OpenSim's {min(osim_err):.1e}..{max(osim_err):.1e}; udot at speed "
          f"{min(udot_err):.1e}..{max(udot_err):.1e}, at rest (M⁻¹ g) {max(rest_err):.1e}")
    assert max(vel_err) < 1e-13 and max(M_err) < 1e-13 and max(rest_err) < 1e-12
    assert max(mine_err) < 1e-7
    assert min(osim_err) > 1e-4 and min(udot_err) > 1e-6
