"""Oracle tests of musclesim.multibody (spatial algebra; RNEA, CRBA, ABA and kinematics on the
tree of a pin.Model) against Pinocchio's own algorithms.

Models: Pinocchio's sample humanoid (free-flyer root) and manipulator, random trees generated here
(branching, every supported joint type, random axes, rotated placements, a free-flyer, a planar
and a fixed root), a URDF with fixed joints (frames merged by Pinocchio), and the shipped jumper.
Random configurations are pin.randomConfiguration (seeded) within finite limits. Errors are
relative to the reference's magnitude: max|x - x_pin| / max(1, max|x_pin|) <= 1e-10.
The symbolic side: the same methods on casadi SX (and MX) evaluated by casadi equal the numeric
ones, and the Jacobian of the symbolic RNEA with respect to the acceleration is M.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from musclesim.errors import ModelFileError
from musclesim.multibody import SUPPORTED_JOINTS, Multibody
from musclesim.multibody import spatial as sp

TOL = 1e-10
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def rel(x, ref) -> float:
    """max|x - ref| / max(1, max|ref|)."""
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    return float(np.max(np.abs(x - ref), initial=0.0) / max(1.0, np.max(np.abs(ref), initial=0.0)))


def check(x, ref, what: str, tol: float = TOL) -> None:
    err = rel(x, ref)
    assert err <= tol, f"{what}: relative error {err:.3g} > {tol:g}"


def dm(x) -> np.ndarray:
    return np.array(ca.DM(x).full())


# --- models ---------------------------------------------------------------------------------------


def finite_limits(model: pin.Model, bound: float = 1.5) -> pin.Model:
    """Position limits of +-bound where Pinocchio's are infinite (or its default +-1.8e308), so
    that pin.randomConfiguration is defined; quaternion and cos/sin coordinates ignore them."""
    lo, up = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lo[~(np.abs(lo) < 1e3)] = -bound
    up[~(np.abs(up) < 1e3)] = bound
    model.lowerPositionLimit, model.upperPositionLimit = lo, up
    return model


def random_rotation(rng) -> np.ndarray:
    quat = rng.normal(size=4)
    return pin.Quaternion(*(quat / np.linalg.norm(quat))).matrix()


def random_placement(rng, scale: float = 0.5) -> pin.SE3:
    return pin.SE3(random_rotation(rng), rng.normal(scale=scale, size=3))


def random_inertia(rng) -> pin.Inertia:
    A = rng.normal(size=(3, 3))
    return pin.Inertia(rng.uniform(0.3, 3.0), rng.normal(scale=0.2, size=3),
                       0.05 * (A @ A.T) + 0.01 * np.eye(3))


def random_axis(rng) -> np.ndarray:
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


JOINT_MAKERS = {
    "RX": lambda r: pin.JointModelRX(), "RY": lambda r: pin.JointModelRY(),
    "RZ": lambda r: pin.JointModelRZ(),
    "RU": lambda r: pin.JointModelRevoluteUnaligned(random_axis(r)),
    "RUBX": lambda r: pin.JointModelRUBX(), "RUBY": lambda r: pin.JointModelRUBY(),
    "RUBZ": lambda r: pin.JointModelRUBZ(),
    "PX": lambda r: pin.JointModelPX(), "PY": lambda r: pin.JointModelPY(),
    "PZ": lambda r: pin.JointModelPZ(),
    "PU": lambda r: pin.JointModelPrismaticUnaligned(random_axis(r)),
    "S": lambda r: pin.JointModelSpherical(), "T": lambda r: pin.JointModelTranslation(),
    "F": lambda r: pin.JointModelFreeFlyer(), "PL": lambda r: pin.JointModelPlanar(),
}


def random_tree(seed: int, n: int, root: str | None, kinds=tuple(JOINT_MAKERS),
                depth_first: bool = True, cycle: bool = False) -> pin.Model:
    """A random branching tree: node k hangs from a random earlier node (or the universe),
    its joint type drawn from ``kinds`` (``root`` fixes the first one's), at a random rotated
    placement, with a random body and an operational frame at a random placement. The joints
    are added in depth-first order, as Pinocchio's parsers do (each subtree's velocities
    contiguous, which pin.crba assumes); ``depth_first=False`` adds them in creation order.
    ``cycle``: node k's type is kinds[k - 1 mod len(kinds)] (every type, anywhere in the tree)."""
    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(0, k + 1)) if k else 0 for k in range(n)]  # nodes 1..n
    children: list[list[int]] = [[] for _ in range(n + 1)]
    for k in range(1, n + 1):
        children[parents[k]].append(k)
    order: list[int] = []

    def visit(k: int) -> None:
        for c in children[k]:
            order.append(c)
            visit(c)
    visit(0)
    if not depth_first:
        order = list(range(1, n + 1))
    model = pin.Model()
    model.name = f"random_tree_{seed}"
    jid = {0: 0}
    for k in order:
        if cycle:
            kind = kinds[(k - 1) % len(kinds)]
        elif k == 1 and root:
            kind = root
        else:
            kind = str(rng.choice([c for c in kinds if c not in ("F", "PL")] if k > 1
                                  else list(kinds)))
        jid[k] = model.addJoint(jid[parents[k]], JOINT_MAKERS[kind](rng), random_placement(rng),
                                f"j{k}_{kind}")
        model.appendBodyToJoint(jid[k], random_inertia(rng), random_placement(rng, 0.1))
        model.addFrame(pin.Frame(f"op{k}", jid[k], random_placement(rng, 0.3),
                                 pin.FrameType.OP_FRAME))
    return finite_limits(model)


FIXED_URDF = """<?xml version="1.0"?>
<robot name="fixed_chain">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 -0.03" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.02" iyy="0.03" izz="0.025" ixy="0.001" ixz="0" iyz="0.002"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0.1 0" rpy="0 0 0"/><mass value="0.7"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.05 0 0.05" rpy="0 0 0"/><mass value="0.4"/>
    <inertia ixx="0.004" iyy="0.005" izz="0.006" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="d"><inertial><origin xyz="0 0 -0.2" rpy="0 0 0"/><mass value="2.0"/>
    <inertia ixx="0.05" iyy="0.05" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="e"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="0.3"/>
    <inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 1" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="fab" type="fixed"><parent link="a"/><child link="b"/>
    <origin xyz="0.2 0 0.1" rpy="0.4 -0.2 0.9"/></joint>
  <joint name="fbc" type="fixed"><parent link="b"/><child link="c"/>
    <origin xyz="0 0.3 0" rpy="-0.5 0.1 0.2"/></joint>
  <joint name="jd" type="continuous"><parent link="c"/><child link="d"/>
    <origin xyz="0.1 0.1 0" rpy="0 0.7 0"/><axis xyz="0.48 0.6 0.64"/></joint>
  <joint name="je" type="prismatic"><parent link="d"/><child link="e"/>
    <origin xyz="0 0 -0.4" rpy="0.2 0.1 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.3" effort="1" velocity="1"/></joint>
</robot>
"""


def jumper() -> pin.Model:
    from musclesim.model.model import load_model

    return finite_limits(load_model().skeleton.model)


def humanoid() -> pin.Model:
    m = pin.buildSampleModelHumanoidRandom()
    lo, up = m.lowerPositionLimit.copy(), m.upperPositionLimit.copy()
    lo[:3], up[:3] = -1.0, 1.0  # the free-flyer's translation
    m.lowerPositionLimit, m.upperPositionLimit = lo, up
    return finite_limits(m)


MODELS = {
    "humanoid": humanoid,
    "manipulator": lambda: finite_limits(pin.buildSampleModelManipulator()),
    "tree_free": lambda: random_tree(1, 12, "F"),
    "tree_planar": lambda: random_tree(2, 10, "PL"),
    "tree_fixed": lambda: random_tree(3, 12, "RU"),
    "tree_prismatic": lambda: random_tree(4, 8, "PU", kinds=("PX", "PY", "PZ", "PU", "RU", "T")),
    "tree_all": lambda: random_tree(5, 2 * len(JOINT_MAKERS), None, cycle=True),
    "fixed_joints_urdf": lambda: finite_limits(pin.buildModelFromXML(FIXED_URDF)),
    "jumper": jumper,
}


@pytest.fixture(scope="module", params=list(MODELS))
def case(request):
    model = MODELS[request.param]()
    pin.seed(7)
    rng = np.random.default_rng(7)
    states = [(pin.randomConfiguration(model), rng.normal(size=model.nv),
               rng.normal(size=model.nv)) for _ in range(3)]
    return request.param, model, Multibody(model), states


# --- numeric oracles ------------------------------------------------------------------------------


def test_every_joint_type_tested():
    seen = {j.shortname() for make in MODELS.values() for j in make().joints[1:]}
    assert seen == set(SUPPORTED_JOINTS)


def test_joint_types_covered(case):
    name, model, mb, _ = case
    assert all(j.type in SUPPORTED_JOINTS for j in mb.joints[1:])
    assert (mb.nq, mb.nv) == (model.nq, model.nv)


def test_rnea_crba_aba_against_pinocchio(case):
    name, model, mb, states = case
    data = model.createData()
    for q, v, a in states:
        tau = mb.rnea(q, v, a)
        check(tau, pin.rnea(model, data, q, v, a), f"{name} rnea")
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        Mm = mb.crba(q)
        check(Mm, M, f"{name} crba")
        assert np.array_equal(Mm, Mm.T)
        check(mb.aba(q, v, tau), pin.aba(model, data, q, v, tau), f"{name} aba")
        check(mb.aba(q, v, tau), a, f"{name} aba(rnea(a)) = a", tol=1e-8)
        check(mb.gravity(q), pin.computeGeneralizedGravity(model, data, q), f"{name} gravity")
        check(mb.nonlinear_effects(q, v), pin.nonLinearEffects(model, data, q, v), f"{name} h")


def test_external_forces(case):
    name, model, mb, states = case
    data = model.createData()
    rng = np.random.default_rng(3)
    q, v, a = states[0]
    fext = [pin.Force(rng.normal(size=6)) for _ in range(model.njoints)]
    tau = mb.rnea(q, v, a, fext)
    check(tau, pin.rnea(model, data, q, v, a, pin.StdVec_Force(fext)), f"{name} rnea f_ext")
    check(mb.aba(q, v, tau, [f.vector for f in fext]), a, f"{name} aba f_ext", tol=1e-8)


def test_kinematics_against_pinocchio(case):
    name, model, mb, states = case
    data = model.createData()
    rng = np.random.default_rng(5)
    for q, v, _ in states:
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        for i, (R, p) in enumerate(mb.forward_kinematics(q)):
            check(R, data.oMi[i].rotation, f"{name} oMi[{i}].R")
            check(p, data.oMi[i].translation, f"{name} oMi[{i}].p")
        placements = mb.frame_placements(q)
        for f in range(model.nframes):
            R, p = placements[f]
            check(R, data.oMf[f].rotation, f"{name} oMf[{model.frames[f].name}].R")
            check(p, data.oMf[f].translation, f"{name} oMf[{model.frames[f].name}].p")
            Rf, pf = mb.frame_placement(q, f)
            assert np.array_equal(Rf, R) and np.array_equal(pf, p)
        for f in range(model.nframes):
            J = pin.getFrameJacobian(model, data, f, LWA)
            check(mb.point_jacobian(q, f), J[:3], f"{name} J[{model.frames[f].name}]")
            r = rng.normal(size=3)  # a point off the frame's origin: v_P = v_F + ω × (oR r)
            Jr = J[:3] - pin.skew(data.oMf[f].rotation @ r) @ J[3:]
            check(mb.point_jacobian(q, f, r), Jr, f"{name} J[{model.frames[f].name}] at r")
        check(mb.com(q), pin.centerOfMass(model, data, q), f"{name} com")
        pin.centerOfMass(model, data, q, v)
        check(mb.com_velocity(q, v), data.vcom[0], f"{name} com velocity")
        check(mb.com_jacobian(q), pin.jacobianCenterOfMass(model, data, q), f"{name} Jcom")


def test_tree_not_depth_first():
    """Joints in creation order, subtrees interleaved: pin.crba assumes each subtree's velocities
    contiguous and is wrong here (by O(1)), so M is checked against the columns of pin.rnea."""
    model = random_tree(1, 12, "F", depth_first=False)
    mb = Multibody(model)
    data = model.createData()
    pin.seed(3)
    q = pin.randomConfiguration(model)
    rng = np.random.default_rng(3)
    v, tau = rng.normal(size=model.nv), rng.normal(size=model.nv)
    z = np.zeros(model.nv)
    g = pin.rnea(model, data, q, z, z)
    M = np.column_stack([pin.rnea(model, data, q, z, e) - g for e in np.eye(model.nv)])
    check(mb.crba(q), M, "crba vs rnea columns")
    check(mb.rnea(q, v, tau), pin.rnea(model, data, q, v, tau), "rnea")
    check(mb.aba(q, v, tau), pin.aba(model, data, q, v, tau), "aba")


# --- symbolic -------------------------------------------------------------------------------------


def test_symbolic_equals_numeric(case):
    name, model, mb, states = case
    q, v, w = (ca.SX.sym(n, k) for n, k in (("q", model.nq), ("v", model.nv), ("w", model.nv)))
    rnea = ca.Function("rnea", [q, v, w], [mb.rnea(q, v, w)])
    aba = ca.Function("aba", [q, v, w], [mb.aba(q, v, w)])
    crba = ca.Function("crba", [q], [mb.crba(q)])
    dtau_da = ca.Function("dtau_da", [q, v, w], [ca.jacobian(mb.rnea(q, v, w), w)])
    kin = ca.Function("kin", [q, v], [mb.com(q), mb.com_velocity(q, v), mb.com_jacobian(q),
                                      *mb.frame_placement(q, model.nframes - 1),
                                      mb.point_jacobian(q, model.nframes - 1)])
    for qn, vn, an in states:
        tau = mb.rnea(qn, vn, an)
        check(dm(rnea(qn, vn, an)).ravel(), tau, f"{name} SX rnea")
        check(dm(aba(qn, vn, tau)).ravel(), mb.aba(qn, vn, tau), f"{name} SX aba")
        M = mb.crba(qn)
        check(dm(crba(qn)), M, f"{name} SX crba")
        check(dm(dtau_da(qn, vn, an)), M, f"{name} d rnea / d a = M")
        out = kin(qn, vn)
        ref = [mb.com(qn), mb.com_velocity(qn, vn), mb.com_jacobian(qn),
               *mb.frame_placement(qn, model.nframes - 1), mb.point_jacobian(qn, model.nframes - 1)]
        for k, (o, r) in enumerate(zip(out, ref, strict=True)):
            check(dm(o).reshape(np.shape(r)), r, f"{name} SX kinematics output {k}")


def test_mx_and_mixed_inputs():
    model = random_tree(11, 6, "F")
    mb = Multibody(model)
    pin.seed(1)
    qn = pin.randomConfiguration(model)
    rng = np.random.default_rng(1)
    vn, an = rng.normal(size=model.nv), rng.normal(size=model.nv)
    q, v, w = ca.MX.sym("q", model.nq), ca.MX.sym("v", model.nv), ca.MX.sym("w", model.nv)
    f = ca.Function("f", [q, v, w], [mb.rnea(q, v, w), mb.aba(q, v, w), mb.crba(q)])
    tau, acc, M = f(qn, vn, an)
    check(dm(tau).ravel(), mb.rnea(qn, vn, an), "MX rnea")
    check(dm(acc).ravel(), mb.aba(qn, vn, an), "MX aba")
    check(dm(M), mb.crba(qn), "MX crba")
    # numeric q with a symbolic acceleration: an SX result, linear in a
    a = ca.SX.sym("a", model.nv)
    g = ca.Function("g", [a], [mb.rnea(qn, vn, a)])
    check(dm(g(an)).ravel(), mb.rnea(qn, vn, an), "numeric q, SX a")
    # symbolic external forces on numeric states; DM and list inputs evaluate as numbers
    fs = [ca.SX.sym(f"f{i}", 6) for i in range(model.njoints)]
    fn = [rng.normal(size=6) for _ in range(model.njoints)]
    h = ca.Function("h", fs, [mb.rnea(qn, vn, an, fs)])
    check(dm(h(*fn)).ravel(), mb.rnea(qn, vn, an, fn), "SX f_ext")
    tau_dm = mb.rnea(ca.DM(qn), list(vn), ca.DM(an).T)
    assert isinstance(tau_dm, np.ndarray)
    check(tau_dm, mb.rnea(qn, vn, an), "DM and list inputs")
    func = mb.casadi_function("aba")
    check(dm(func(qn, vn, an)).ravel(), mb.aba(qn, vn, an), "casadi_function('aba')")


# --- spatial algebra ------------------------------------------------------------------------------


@pytest.mark.parametrize("symbolic", [False, True])
def test_spatial_algebra_against_pinocchio(symbolic):
    rng = np.random.default_rng(2)
    M = random_placement(rng)
    A = sp.placement(M)
    m, f, u = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
    inertia = random_inertia(rng)
    I6 = rng.normal(size=(6, 6))
    I6 = I6 @ I6.T

    vals = {"A": A, "m": m, "f": f, "u": u, "I": I6}
    if symbolic:  # the same functions on SX symbols, evaluated by casadi
        syms = {"A": (ca.SX.sym("R", 3, 3), ca.SX.sym("p", 3)), "I": ca.SX.sym("I", 6, 6),
                **{k: ca.SX.sym(k, 6) for k in "mfu"}}
        inputs = [*syms["A"], *(syms[k] for k in "mfuI")]

        def run(fun, *keys):
            F = ca.Function("F", inputs, [fun(*(syms[k] for k in keys))])
            return dm(F(*A, m, f, u, I6)).ravel()
    else:
        def run(fun, *keys):
            return np.asarray(fun(*(vals[k] for k in keys))).ravel()

    motion, force = pin.Motion(m), pin.Force(f)
    check(run(sp.motion_act, "A", "m"), M.act(motion).vector, "motion_act")
    check(run(sp.motion_act_inv, "A", "m"), M.actInv(motion).vector, "motion_act_inv")
    check(run(sp.force_act, "A", "f"), M.act(force).vector, "force_act")
    check(run(sp.force_act_inv, "A", "f"), M.actInv(force).vector, "force_act_inv")
    check(run(sp.motion_matrix, "A"), M.action.ravel(), "motion_matrix")
    check(run(sp.force_matrix, "A"), M.dualAction.ravel(), "force_matrix")
    cross_m, cross_f = pin.Motion(u).cross(motion).vector, pin.Motion(u).cross(force).vector
    check(run(sp.crm, "u", "m"), cross_m, "crm")
    check(run(sp.crf, "u", "f"), cross_f, "crf")
    check(run(lambda a, b: sp.crm_matrix(a) @ b, "u", "m"), cross_m, "crm_matrix")
    check(run(lambda a, b: sp.crf_matrix(a) @ b, "u", "f"), cross_f, "crf_matrix")
    check(run(lambda a, b: sp.crm(a, b), "u", "u"), np.zeros(6), "v × v = 0")
    check(run(sp.inertia_to_parent, "A", "I"),
          (M.dualAction @ I6 @ M.inverse().action).ravel(), "inertia_to_parent")
    # columns side by side: 6×k motions and forces
    S = np.column_stack([m, u])
    check(sp.motion_act(A, S), np.column_stack([M.act(motion).vector,
                                                M.act(pin.Motion(u)).vector]), "6×k motions")
    # rigid inertias are numeric parameters moved by (possibly symbolic) placements
    RI = sp.RigidInertia.from_pin(inertia)
    check(RI.matrix(), inertia.matrix(), "RigidInertia.matrix")
    check(RI.mul(m), (inertia * motion).vector, "RigidInertia.mul")
    check(run(lambda P: RI.transform(P).matrix(), "A"), M.act(inertia).matrix().ravel(),
          "RigidInertia.transform")
    check((RI + RI.transform(A)).matrix(), inertia.matrix() + M.act(inertia).matrix(),
          "RigidInertia sum")
    # composition and inverse of placements
    N = random_placement(rng)
    R, p = sp.compose(A, sp.placement(N))
    check(R, (M * N).rotation, "compose R")
    check(p, (M * N).translation, "compose p")
    R, p = sp.inverse(A)
    check(R, M.inverse().rotation, "inverse R")
    check(p, M.inverse().translation, "inverse p")


def test_rotations():
    rng = np.random.default_rng(4)
    for _ in range(3):
        u, t = random_axis(rng), rng.uniform(-3, 3)
        check(sp.rotation_about(u, np.cos(t), np.sin(t)), pin.AngleAxis(t, u).matrix(), "axis")
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        check(sp.quaternion_rotation(*quat), pin.Quaternion(quat).matrix(), "quaternion")
    for k in range(3):
        check(sp.rotation_about(np.eye(3)[k], np.cos(0.3), np.sin(0.3)),
              pin.AngleAxis(0.3, np.eye(3)[k]).matrix(), "coordinate axis")


# --- errors ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("joint", [pin.JointModelSphericalZYX(), pin.JointModelHX(0.1),
                                   pin.JointModelUniversal(np.array([1.0, 0, 0]),
                                                           np.array([0, 1.0, 0]))])
def test_unsupported_joint(joint):
    model = pin.Model()
    model.name = "odd_model"
    jid = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "fine")
    model.addJoint(jid, joint, pin.SE3.Identity(), "odd")
    with pytest.raises(ModelFileError) as err:
        Multibody(model)
    msg = str(err.value)
    assert msg.startswith("odd_model, field 'joint': joint 'odd'")
    assert joint.shortname() in msg
    for name in SUPPORTED_JOINTS:
        assert name in err.value.valid
    with pytest.raises(ModelFileError, match="my.urdf"):
        Multibody(model, source="my.urdf")
