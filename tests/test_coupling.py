"""Oracle tests of musclesim.multibody.coupling (coordinates that are functions of others).

1. Linear couplings against Pinocchio's own mimic joints (``pin.transformJointIntoMimic``): the
   same tree with the mimicking joints made dependent. Pinocchio 4.1 evaluates rnea, crba,
   nonLinearEffects, computeGeneralizedGravity, centerOfMass, jacobianCenterOfMass, frame
   placements and frame Jacobians on mimic models; aba (and computeAllTerms, computeMinverse,
   the RNEA derivatives) raise "does not support Joint Mimic", so the forward-dynamics oracle is
   Pinocchio's M and h on the mimic model: a = M⁻¹ (τ - h). (pin.crba in its default LOCAL
   convention is right on a fresh Data only: on a reused one, the entries between the joints
   below a mimic joint and those above it carry something of the previous call's; the WORLD
   convention on a fresh Data is used.)
2. Spline couplings against OpenSim 4.6 (child processes: opensim and casadi cannot share one):
   OpenSim's SimmSpline values and derivatives, and a two-body leg (a hip PinJoint, a knee
   CustomJoint rotating about its z axis by the knee angle and translating along its x and y
   axes by SimmSplines of it, the knots of OpenSim's gait2392 knee), built through the opensim
   API; at random states (one past the splines' knots) the mass matrix (calcM), the
   accelerations under gravity (realizeAcceleration, getUDot), the nonlinear effects h(q, v)
   (g(q) at rest) and the COM equal those of the same leg as a pin.Model (the knee translations
   prismatic joints coupled to the knee angle).
3. A passive simulation of that leg with RK4 conserves its energy as the step shrinks, at the
   fourth order when no step straddles a knot.
4. numpy, casadi SX and MX agree; G is casadi's Jacobian of φ, Ġ v_i that of G v_i along v_i,
   and each spline derivative casadi's derivative of the value.
Errors are relative: max|x - ref| / max(1, max|ref|).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from musclesim.errors import UsageError
from musclesim.multibody import Multibody
from musclesim.multibody.coupling import (
    Constant,
    CoupledMultibody,
    Coupling,
    LinearFunction,
    SimmSpline,
)

TOL = 1e-10
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
HAS_OPENSIM = importlib.util.find_spec("opensim") is not None


def rel(x, ref) -> float:
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    return float(np.max(np.abs(x - ref), initial=0.0) / max(1.0, np.max(np.abs(ref), initial=0.0)))


def check(x, ref, what: str, tol: float = TOL) -> float:
    err = rel(x, ref)
    assert err <= tol, f"{what}: relative error {err:.3g} > {tol:g}"
    return err


def dm(x) -> np.ndarray:
    return np.array(ca.DM(x).full())


# --- 1. Pinocchio mimic joints --------------------------------------------------------------------


def _chain_model() -> pin.Model:
    """A branching tree of unaligned revolute and prismatic joints (seeded)."""
    rng = np.random.default_rng(11)

    def axis():
        a = rng.normal(size=3)
        return a / np.linalg.norm(a)

    def se3(scale=0.4):
        quat = rng.normal(size=4)
        return pin.SE3(pin.Quaternion(*(quat / np.linalg.norm(quat))).matrix(),
                       rng.normal(scale=scale, size=3))

    def inertia():
        A = rng.normal(size=(3, 3))
        return pin.Inertia(rng.uniform(0.3, 3.0), rng.normal(scale=0.2, size=3),
                           0.05 * (A @ A.T) + 0.01 * np.eye(3))

    m = pin.Model()
    m.name = "mimic_tree"
    spec = [(0, pin.JointModelPX()), (1, pin.JointModelRevoluteUnaligned(axis())),
            (2, pin.JointModelPrismaticUnaligned(axis())), (1, pin.JointModelRY()),
            (4, pin.JointModelRevoluteUnaligned(axis())), (2, pin.JointModelPZ())]
    for k, (parent, jm) in enumerate(spec, start=1):
        j = m.addJoint(parent, jm, se3(), f"j{k}")
        m.appendBodyToJoint(j, inertia(), se3(0.1))
        m.addFrame(pin.Frame(f"op{k}", j, se3(0.3), pin.FrameType.OP_FRAME))
    return m


#: model, [(primary joint, secondary joint, scaling, offset)] (Pinocchio wants primary < secondary)
MIMIC_CASES = {
    "manipulator": (pin.buildSampleModelManipulator, [(2, 4, 1.5, 0.3)]),
    "humanoid": (pin.buildSampleModelHumanoid, [(3, 9, -0.7, 0.1), (4, 12, 1.3, 0.0),
                                               (2, 6, 0.4, -0.2)]),
    # a prismatic primary with a revolute and a prismatic secondary, and a revolute primary
    "tree": (_chain_model, [(1, 2, 2.0, 0.1), (1, 4, -1.0, 0.2), (3, 6, 0.5, -0.05)]),
}


@pytest.fixture(scope="module", params=list(MIMIC_CASES))
def mimic(request):
    build, pairs = MIMIC_CASES[request.param]
    full = build()
    mm = full
    for primary, secondary, scale, offset in pairs:
        mm = pin.transformJointIntoMimic(mm, primary, secondary, scale, offset)
    cm = CoupledMultibody(full, [Coupling(full.names[s], full.names[p], LinearFunction(k, c))
                                 for p, s, k, c in pairs])
    rng = np.random.default_rng(3)
    lo = np.where(np.abs(mm.lowerPositionLimit) < 1e3, mm.lowerPositionLimit, -1.5)
    up = np.where(np.abs(mm.upperPositionLimit) < 1e3, mm.upperPositionLimit, 1.5)
    pin.seed(3)
    states = [(pin.randomConfiguration(mm, lo, up), rng.normal(size=mm.nv), rng.normal(size=mm.nv))
              for _ in range(4)]
    return request.param, full, mm, cm, states


def test_mimic_sizes_and_configuration(mimic):
    """The independent coordinates are the mimic model's: same sizes, and φ(q_i) puts the
    joints where Pinocchio's mimic joints are (joint placements)."""
    name, full, mm, cm, states = mimic
    assert (cm.nq, cm.nv) == (mm.nq, mm.nv)
    d = mm.createData()
    for qi, _, _ in states:
        pin.forwardKinematics(mm, d, qi)
        oM = cm.forward_kinematics(qi)
        for j in range(1, full.njoints):
            check(oM[j][0], d.oMi[j].rotation, f"{name} oMi[{j}].R")
            check(oM[j][1], d.oMi[j].translation, f"{name} oMi[{j}].p")


def test_mimic_dynamics_against_pinocchio(mimic):
    """M, rnea, nonlinear effects, gravity and forward dynamics equal Pinocchio's on its mimic
    model (forward dynamics: Pinocchio's own M and h, its aba refusing mimic joints)."""
    name, full, mm, cm, states = mimic
    d = mm.createData()
    with pytest.raises(RuntimeError, match="[Mm]imic"):
        pin.aba(mm, d, states[0][0], states[0][1], states[0][2])
    worst = {}
    for qi, vi, ai in states:
        # Convention.WORLD on a fresh Data: the default LOCAL one, on a Data used before,
        # leaves part of the previous call in the entries across a mimic joint
        M = pin.crba(mm, mm.createData(), qi, pin.Convention.WORLD)
        h = pin.nonLinearEffects(mm, d, qi, vi)
        tau = pin.rnea(mm, d, qi, vi, ai)
        for what, mine, ref in [
            ("crba", cm.crba(qi), M),
            ("rnea", cm.rnea(qi, vi, ai), tau),
            ("nle", cm.nonlinear_effects(qi, vi), h),
            ("gravity", cm.gravity(qi), pin.computeGeneralizedGravity(mm, d, qi)),
            ("aba", cm.aba(qi, vi, ai), np.linalg.solve(M, ai - h)),
            ("aba(rnea)", cm.aba(qi, vi, tau), ai),
        ]:
            worst[what] = max(worst.get(what, 0.0), check(mine, ref, f"{name} {what}"))
    print(name, {k: f"{v:.1e}" for k, v in worst.items()})


def test_mimic_kinematics_against_pinocchio(mimic):
    """COM, COM Jacobian, frame placements and frame-origin Jacobians in the independent
    coordinates equal Pinocchio's on the mimic model."""
    name, full, mm, cm, states = mimic
    d = mm.createData()
    for qi, vi, _ in states:
        check(cm.com(qi), pin.centerOfMass(mm, d, qi), f"{name} com")
        check(cm.com_jacobian(qi), pin.jacobianCenterOfMass(mm, d, qi), f"{name} Jcom")
        check(cm.com_velocity(qi, vi), pin.jacobianCenterOfMass(mm, d, qi) @ vi,
              f"{name} com velocity")
        pin.framesForwardKinematics(mm, d, qi)
        oMf = cm.frame_placements(qi)
        for f in range(len(full.frames)):
            check(oMf[f][0], d.oMf[f].rotation, f"{name} oMf[{f}].R")
            check(oMf[f][1], d.oMf[f].translation, f"{name} oMf[{f}].p")
        pin.computeJointJacobians(mm, d, qi)
        for f in range(1, len(full.frames)):
            ref = pin.getFrameJacobian(mm, d, f, LWA)[:3]
            check(cm.point_jacobian(qi, f), ref, f"{name} J frame {full.frames[f].name}")


# --- the leg: a knee whose translations are SimmSplines of its angle ------------------------------

#: knots of the tibia's translations against the knee angle in OpenSim's gait2392 model (knee_r)
KNEE_TX = ([-2.0944, -1.74533, -1.39626, -1.0472, -0.698132, -0.349066, -0.174533, 0.197344,
            0.337395, 0.490178, 1.52146, 2.0944],
           [-0.0032, 0.00179, 0.00411, 0.0041, 0.00212, -0.001, -0.0031, -0.005227, -0.005435,
            -0.005574, -0.005435, -0.00525])
KNEE_TY = ([-2.0944, -1.22173, -0.523599, -0.349066, -0.174533, 0.159149, 2.0944],
           [-0.4226, -0.4082, -0.399, -0.3976, -0.3966, -0.395264, -0.396])

#: the leg, as both sides build it: inertias (xx, yy, zz, xy, xz, yz) about the COM in body
#: axes; joint frames by location and X-Y-Z body-fixed Euler angles (OpenSim's orientation)
LEG = {
    "gravity": [0.0, -9.80665, 0.0],
    "thigh": {"mass": 9.3014, "com": [0.004, -0.17, 0.003],
              "inertia": [0.1339, 0.0351, 0.1412, 0.004, 0.001, 0.002]},
    "shank": {"mass": 3.7075, "com": [0.002, -0.1867, -0.004],
              "inertia": [0.0504, 0.0051, 0.0511, 0.0012, 0.0004, 0.0008]},
    "hip": {"parent_location": [0.0, 1.0, 0.05], "parent_orientation": [0.05, -0.1, 0.2],
            "child_location": [0.0, 0.02, 0.0], "child_orientation": [0.0, 0.0, -0.1]},
    "knee": {"parent_location": [0.003, -0.01, 0.0], "parent_orientation": [0.02, 0.03, -0.1],
             "child_location": [0.0, 0.01, 0.002], "child_orientation": [0.0, 0.04, 0.1]},
    "knee_tx": KNEE_TX,
    "knee_ty": KNEE_TY,
}

#: builds LEG through the opensim API (stdin: LEG and the .osim path), prints it to the
#: file and answers SimmSpline samples (stdout: JSON); run in a child Python without casadi
OSIM_BUILD = r"""
import json, sys
import opensim as osim

req = json.loads(sys.stdin.read())
leg = req["leg"]
osim.Logger.removeFileSink()
osim.Logger.setLevelString("warn")
V = lambda v: osim.Vec3(*v)


def body(name):
    b = leg[name]
    return osim.Body(name, b["mass"], V(b["com"]), osim.Inertia(*b["inertia"]))


def spline(knots):
    s = osim.SimmSpline()
    for a, b in zip(*knots):
        s.addPoint(a, b)
    return s


model = osim.Model()
model.setName("coupled_leg")
model.setGravity(V(leg["gravity"]))
thigh, shank = body("thigh"), body("shank")
model.addBody(thigh)
model.addBody(shank)
h = leg["hip"]
hip = osim.PinJoint("hip", model.getGround(), V(h["parent_location"]),
                    V(h["parent_orientation"]), thigh, V(h["child_location"]),
                    V(h["child_orientation"]))
hip.updCoordinate().setName("hip_flexion")
model.addJoint(hip)
st = osim.SpatialTransform()
names = osim.ArrayStr()
names.append("knee_angle")
for index, axis, function in [(2, (0, 0, 1), osim.LinearFunction(1.0, 0.0)),
                              (3, (1, 0, 0), spline(leg["knee_tx"])),
                              (4, (0, 1, 0), spline(leg["knee_ty"]))]:
    ta = st.updTransformAxis(index)
    ta.setCoordinateNames(names)
    ta.setAxis(osim.Vec3(*axis))
    ta.set_function(function)
k = leg["knee"]
knee = osim.CustomJoint("knee", thigh, V(k["parent_location"]), V(k["parent_orientation"]),
                        shank, V(k["child_location"]), V(k["child_orientation"]), st)
model.addJoint(knee)
model.finalizeConnections()
model.printToXML(req["path"])
out = {}
for key in ("knee_tx", "knee_ty"):
    s = spline(leg[key])
    rows = []
    for x in req["points"]:
        v = osim.Vector(1, x)
        rows.append([s.calcValue(v), s.calcDerivative(osim.StdVectorInt([0]), v),
                     s.calcDerivative(osim.StdVectorInt([0, 0]), v)])
    out[key] = rows
print(json.dumps(out))
"""


def _euler_xyz(angles) -> np.ndarray:
    """OpenSim's orientation: X-Y-Z body-fixed Euler angles, R = Rx(a) Ry(b) Rz(c)."""
    a, b, c = angles
    rx = pin.utils.rotate("x", a)
    ry = pin.utils.rotate("y", b)
    rz = pin.utils.rotate("z", c)
    return rx @ ry @ rz


def _frame(location, orientation) -> pin.SE3:
    return pin.SE3(_euler_xyz(orientation), np.asarray(location, float))


def _inertia(b) -> pin.Inertia:
    xx, yy, zz, xy, xz, yz = b["inertia"]
    Ic = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return pin.Inertia(b["mass"], np.asarray(b["com"], float), Ic)


def leg_model() -> pin.Model:
    """LEG as a pin.Model: hip RZ; knee PX, PY (massless, the translations in the knee's
    parent frame) then RZ carrying the shank. Each OpenSim joint connects its parent offset
    frame F (on the parent body) to its child offset frame M (on the child body): the pin
    joint frame is M, the body sits at M⁻¹ of the child offset placement."""
    m = pin.Model()
    m.name = "coupled_leg"
    m.gravity = pin.Motion(np.array(LEG["gravity"]), np.zeros(3))
    h, k = LEG["hip"], LEG["knee"]
    thigh_in_M = _frame(h["child_location"], h["child_orientation"]).inverse()
    shank_in_M = _frame(k["child_location"], k["child_orientation"]).inverse()
    hip = m.addJoint(0, pin.JointModelRZ(), _frame(h["parent_location"], h["parent_orientation"]),
                     "hip_flexion")
    m.appendBodyToJoint(hip, _inertia(LEG["thigh"]), thigh_in_M)
    m.addFrame(pin.Frame("thigh", hip, thigh_in_M, pin.FrameType.BODY))
    tx = m.addJoint(hip, pin.JointModelPX(),
                    thigh_in_M * _frame(k["parent_location"], k["parent_orientation"]), "knee_tx")
    ty = m.addJoint(tx, pin.JointModelPY(), pin.SE3.Identity(), "knee_ty")
    knee = m.addJoint(ty, pin.JointModelRZ(), pin.SE3.Identity(), "knee_angle")
    m.appendBodyToJoint(knee, _inertia(LEG["shank"]), shank_in_M)
    m.addFrame(pin.Frame("shank", knee, shank_in_M, pin.FrameType.BODY))
    return m


def leg_couplings() -> list[Coupling]:
    return [Coupling("knee_tx", "knee_angle", SimmSpline(*KNEE_TX)),
            Coupling("knee_ty", "knee_angle", SimmSpline(*KNEE_TY))]


@pytest.fixture(scope="module")
def leg() -> CoupledMultibody:
    return CoupledMultibody(leg_model(), leg_couplings())


def leg_states(n: int = 10, seed: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random (q_i, v_i) of the leg: hip in [-1, 1.5], knee in gait2392's range [-2.09, 0.17]
    (every spline interval), speeds N(0, 2); then a knee angle past the splines' last knot
    (2.0944), where OpenSim extends them by their tangents, and a state at rest."""
    rng = np.random.default_rng(seed)
    states = [(np.array([rng.uniform(-1.0, 1.5), rng.uniform(-2.09, 0.17)]),
               rng.normal(scale=2.0, size=2)) for _ in range(n - 1)]
    states.append((np.array([0.3, 2.3]), np.array([1.0, -1.5])))
    states.append((np.array([-0.4, -1.0]), np.zeros(2)))  # at rest
    return states


@pytest.fixture(scope="module")
def opensim_leg(tmp_path_factory):
    """OpenSim's answers on the leg: SimmSpline samples and, at leg_states(), M, udot, g(q),
    COM (the leg built through the API in one child process, evaluated by
    musclesim.exchange.opensim_oracle in another)."""
    from musclesim.exchange.opensim_oracle import opensim_evaluate

    path = tmp_path_factory.mktemp("coupled_leg") / "coupled_leg.osim"
    points = [float(x) for x in np.linspace(-2.6, 2.6, 521)]
    points += list(KNEE_TX[0]) + list(KNEE_TY[0])
    proc = subprocess.run([sys.executable, "-c", OSIM_BUILD], capture_output=True, text=True,
                          input=json.dumps({"leg": LEG, "path": str(path), "points": points}),
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    splines = json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])
    states = leg_states()
    answer = opensim_evaluate({"model": str(path), "joints": ["hip_flexion", "knee_angle"],
                               "muscles": [], "F0": [],
                               "states": [list(q) + list(v) for q, v in states]})
    return {"points": points, "splines": splines, "states": states, "answer": answer}


@pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")
def test_simm_spline_against_opensim(opensim_leg):
    """SimmSpline's value, slope and curvature equal OpenSim's on [-2.6, 2.6] (past both ends:
    tangent-line extension) and at the knots."""
    x = np.array(opensim_leg["points"])
    for key, knots in (("knee_tx", KNEE_TX), ("knee_ty", KNEE_TY)):
        ref = np.array(opensim_leg["splines"][key])
        s = SimmSpline(*knots)
        mine = np.array([s.evaluate(p) for p in x])
        for k, what in enumerate(("value", "first derivative", "second derivative")):
            err = float(np.max(np.abs(mine[:, k] - ref[:, k])))
            assert err <= 1e-14, f"{key} {what}: max abs error {err:.3g}"
        # the vectorised numpy evaluation is the scalar one
        vec = np.array(s.evaluate(x)).T
        assert np.array_equal(vec, mine)


@pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")
def test_leg_against_opensim(leg, opensim_leg):
    """calcM, the accelerations under gravity and the COM of the OpenSim leg equal the coupled
    pin model's in (hip, knee) at every state. The oracle's "gravity" is minus Simbody's
    calcTreeEquivalentMobilityForces of the gravity body forces, which also counts the
    inertial forces of the velocities: it is h(q, v) = g(q) + C(q, v) v, g(q) at rest."""
    answer = opensim_leg["answer"]
    assert [c["name"] for c in answer["coordinates"]] == ["hip_flexion", "knee_angle"]
    assert answer["total_mass"] == pytest.approx(LEG["thigh"]["mass"] + LEG["shank"]["mass"])
    worst: dict[str, float] = {}
    for (qi, vi), row in zip(opensim_leg["states"], answer["at_states"], strict=True):
        for what, mine, ref in [("M", leg.crba(qi), row["M"]),
                                ("udot", leg.aba(qi, vi), row["udot"]),
                                ("h", leg.nonlinear_effects(qi, vi), row["gravity"]),
                                ("com", leg.com(qi), row["com"])]:
            worst[what] = max(worst.get(what, 0.0), check(mine, ref, f"{what} at {qi}, {vi}",
                                                          1e-8))
    qi, vi = opensim_leg["states"][-1]
    assert not vi.any()
    worst["gravity"] = check(leg.gravity(qi), answer["at_states"][-1]["gravity"], "g(q)", 1e-8)
    print({k: f"{v:.1e}" for k, v in worst.items()})


# --- 3. energy ------------------------------------------------------------------------------------


def _rk4(cm: CoupledMultibody) -> tuple[ca.Function, ca.Function]:
    """One RK4 step y, h -> y(h) of the passive ẏ = (v_i, aba(q_i, v_i)), y = (q_i, v_i), and
    the energy E(y) = ½ v_iᵀ M_i v_i - m g·c, as casadi Functions of cm's symbolic methods
    (equal to the numpy ones: test_casadi_equals_numpy)."""
    n = cm.nq
    y, h = ca.SX.sym("y", 2 * n), ca.SX.sym("h")

    def f(y):
        return ca.vertcat(y[n:], cm.aba(y[:n], y[n:]))

    k1 = f(y)
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    step = ca.Function("rk4", [y, h], [y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])
    energy = ca.Function("E", [y], [cm.kinetic_energy(y[:n], y[n:]) + cm.potential_energy(y[:n])])
    return step, energy


def _energy_drift(cm: CoupledMultibody, y0, T: float, n: int, knots=None) -> float:
    """max |E(t) - E(0)| over a passive RK4 run of n steps of T / n. With ``knots`` (of the
    knee angle, y[1]), a step that crosses one is split where the RK4 solution reaches it
    (regula falsi on the sub-step), so that no step straddles a knot."""
    step, energy = _rk4(cm)

    def advance(y, h):
        y1 = np.array(step(y, h)).ravel()
        crossed = [] if knots is None else [k for k in knots if (y[1] - k) * (y1[1] - k) < 0]
        if not crossed:
            return y1
        knot = min(crossed, key=lambda k: abs(k - y[1]))
        lo, hi, glo, ghi = 0.0, h, y[1] - knot, y1[1] - knot
        t = h * glo / (glo - ghi)
        for _ in range(60):
            g = float(step(y, t)[1]) - knot
            if abs(g) < 1e-14:
                break
            if g * glo < 0:
                hi, ghi = t, g
            else:
                lo, glo = t, g
            t = lo - glo * (hi - lo) / (ghi - glo)
        return advance(np.array(step(y, t)).ravel(), h - t)

    y = np.asarray(y0, dtype=float)
    E0 = float(energy(y))
    drift = 0.0
    for _ in range(n):
        y = advance(y, T / n)
        drift = max(drift, abs(float(energy(y)) - E0))
    return drift


Y0 = np.array([0.9, -0.3, -3.0, -4.0])  # the knee swings over [-1.73, 0.63]: 9 knots


def test_energy_is_conserved(leg):
    """A passive swing of the leg keeps its energy: with steps that end on the splines' knots
    the drift falls at RK4's order (×16 a halving). With fixed steps it falls at about the
    second order only, erratically: the accelerations contain f'' (through Ġ v_i), continuous
    but kinked at the knots (a C2 spline's third derivative jumps), so a step straddling a knot
    makes an O(h²) error."""
    E = float(leg.kinetic_energy(Y0[:2], Y0[2:]))
    knots = sorted(set(KNEE_TX[0]) | set(KNEE_TY[0]))
    steps = (150, 300, 600, 1200)
    landed = [_energy_drift(leg, Y0, 0.6, n, knots) for n in steps]
    orders = [float(np.log2(a / b)) for a, b in zip(landed, landed[1:], strict=False)]
    fixed = [_energy_drift(leg, Y0, 0.6, n) for n in (steps[0], steps[-1])]
    print(f"kinetic energy {E:.3g} J; drift on knots", [f"{d:.2e}" for d in landed],
          "orders", [f"{o:.2f}" for o in orders], "; fixed steps", [f"{d:.2e}" for d in fixed])
    assert min(orders) > 3.5
    assert landed[-1] < 1e-10 * E
    assert fixed[-1] < fixed[0] / 16  # 8 times smaller steps: at least order 4/3


def test_energy_is_conserved_by_a_polynomial_spline():
    """A SimmSpline of four knots is the cubic through them, one of three knots the parabola:
    no knot inside, so fixed RK4 steps conserve the energy at the fourth order."""
    cm = CoupledMultibody(leg_model(), [
        Coupling("knee_tx", "knee_angle",
                 SimmSpline([-2.0944, -1.0472, 0.0, 2.0944], [-0.0032, 0.0041, -0.004, -0.00525])),
        Coupling("knee_ty", "knee_angle",
                 SimmSpline([-2.0944, -0.349066, 2.0944], [-0.4226, -0.3976, -0.396]))])
    drifts = [_energy_drift(cm, Y0, 0.6, n) for n in (150, 300, 600)]
    orders = [float(np.log2(a / b)) for a, b in zip(drifts, drifts[1:], strict=False)]
    print("drift", [f"{d:.2e}" for d in drifts], "orders", [f"{o:.2f}" for o in orders])
    assert min(orders) > 3.5


# --- 4. numpy = casadi; G = ∂φ/∂q_i ---------------------------------------------------------------


def _coupled_cases():
    full = _chain_model()
    chain = CoupledMultibody(full, [
        Coupling("j2", "j1", SimmSpline(*KNEE_TX)),
        Coupling("j4", "j5", LinearFunction(-0.8, 0.1)),   # the independent one comes later
        Coupling("j6", "j3", SimmSpline([-1.0, 0.0, 1.0], [0.1, 0.3, -0.2])),  # a parabola
    ])
    return {"leg": CoupledMultibody(leg_model(), leg_couplings()), "chain": chain}


@pytest.mark.parametrize("name", ["leg", "chain"])
def test_casadi_equals_numpy(name):
    cm = _coupled_cases()[name]
    rng = np.random.default_rng(8)
    q = ca.SX.sym("q", cm.nq)
    v = ca.SX.sym("v", cm.nv)
    a = ca.SX.sym("a", cm.nv)
    qm, vm, am = ca.MX.sym("q", cm.nq), ca.MX.sym("v", cm.nv), ca.MX.sym("a", cm.nv)
    quantities = {
        "configuration": lambda q, v, a: cm.configuration(q),
        "G": lambda q, v, a: cm.coupling_jacobian(q),
        "Gdot v": lambda q, v, a: cm.coupling_bias(q, v),
        "acceleration": lambda q, v, a: cm.acceleration(q, v, a),
        "rnea": lambda q, v, a: cm.rnea(q, v, a),
        "crba": lambda q, v, a: cm.crba(q),
        "nle": lambda q, v, a: cm.nonlinear_effects(q, v),
        "aba": lambda q, v, a: cm.aba(q, v, a),
        "aba tau_full": lambda q, v, a: cm.aba(q, v, tau_full=cm.velocity(q, a)),
        "com": lambda q, v, a: cm.com(q),
        "Jcom": lambda q, v, a: cm.com_jacobian(q),
        "J": lambda q, v, a: cm.point_jacobian(q, len(cm.multibody.frame_names) - 1,
                                               (0.1, -0.2, 0.05)),
        "energy": lambda q, v, a: cm.kinetic_energy(q, v) + cm.potential_energy(q),
    }
    fs = {k: ca.Function("f", [q, v, a], [f(q, v, a)]) for k, f in quantities.items()}
    fm = {k: ca.Function("f", [qm, vm, am], [f(qm, vm, am)]) for k, f in quantities.items()}
    for _ in range(4):
        qi = rng.uniform(-1.8, 1.8, cm.nq)
        vi, ai = rng.normal(size=cm.nv), rng.normal(size=cm.nv)
        for k, f in quantities.items():
            ref = np.asarray(f(qi, vi, ai), float)
            shape = ref.shape if ref.ndim == 2 else (ref.size, 1)
            check(dm(fs[k](qi, vi, ai)), ref.reshape(shape), f"{name} {k} SX", 1e-13)
            check(dm(fm[k](qi, vi, ai)), ref.reshape(shape), f"{name} {k} MX", 1e-13)
    f = cm.casadi_function("aba")
    check(dm(f(qi, vi, ai)).ravel(), cm.aba(qi, vi, ai), f"{name} casadi_function aba", 1e-13)


@pytest.mark.parametrize("name", ["leg", "chain"])
def test_G_is_the_jacobian_of_phi(name):
    """Every joint of these models has nq = nv = 1, so G = ∂φ/∂q_i and Ġ v_i = (∂(G v_i)/∂q_i)
    v_i; casadi differentiates the symbolic φ (through the splines' if_else pieces)."""
    cm = _coupled_cases()[name]
    q, v = ca.SX.sym("q", cm.nq), ca.SX.sym("v", cm.nv)
    phi = cm.configuration(q)
    G = cm.coupling_jacobian(q)
    Gv = G @ v
    jac = ca.Function("derivatives", [q, v], [ca.jacobian(phi, q), G, ca.jacobian(Gv, q) @ v,
                                      cm.coupling_bias(q, v)])
    rng = np.random.default_rng(9)
    for _ in range(6):
        qi, vi = rng.uniform(-2.3, 2.3, cm.nq), rng.normal(size=cm.nv)
        dphi, Gs, dGv, bias = (dm(x) for x in jac(qi, vi))
        check(Gs, dphi, f"{name} G vs dphi/dq", 1e-14)
        check(bias, dGv, f"{name} Gdot v", 1e-14)
        check(cm.coupling_jacobian(qi), dphi,
              f"{name} numeric G", 1e-14)


def test_spline_derivatives_are_casadis():
    """f' and f'' of SimmSpline (and LinearFunction, Constant) equal casadi's derivatives of
    the symbolic value, inside the knots, at them and past both ends."""
    x = ca.SX.sym("x")
    for fn in (SimmSpline(*KNEE_TX), SimmSpline(*KNEE_TY), SimmSpline([0.0, 1.0], [1.0, 3.0]),
               SimmSpline([-1.0, 0.2, 1.0], [0.1, 0.3, -0.2]),
               SimmSpline([-1.0, 0.2, 1.0, 1.5], [0.1, 0.3, -0.2, 0.4]),
               LinearFunction(-0.7, 0.2), Constant(0.3)):
        val, d1, d2 = fn.evaluate(x)
        f = ca.Function("f", [x], [val, d1, d2, ca.jacobian(val, x), ca.hessian(val, x)[0]])
        knots = getattr(fn, "x", (0.0,))
        for p in list(np.linspace(-2.5, 2.5, 41)) + [k + e for k in knots for e in (-1e-9, 1e-9)]:
            v, a1, a2, j1, j2 = (float(y) for y in f(p))
            ref = fn.evaluate(p)
            assert abs(v - ref[0]) <= 1e-15 and abs(a1 - ref[1]) <= 1e-15
            assert abs(a2 - ref[2]) <= 1e-15
            assert abs(j1 - a1) <= 1e-14 and abs(j2 - a2) <= 1e-14, (fn, p)


def test_simm_spline_shapes():
    """Two knots: a line; three: the parabola through them; four or more: cubic ends (the
    third derivative of the first and last intervals is that of the cubic through the four
    end knots), C2 inside, tangent lines outside."""
    line = SimmSpline([0.0, 2.0], [1.0, 5.0])
    assert line.evaluate(3.0) == (7.0, 2.0, 0.0) and line.evaluate(-1.0) == (-1.0, 2.0, 0.0)
    par = SimmSpline([-1.0, 0.5, 2.0], [1.0, -0.5, 4.0])
    coef = np.polyfit([-1.0, 0.5, 2.0], [1.0, -0.5, 4.0], 2)
    for p in (-0.7, 0.1, 1.9):
        assert par(p) == pytest.approx(np.polyval(coef, p), abs=1e-14)
    xs, ys = np.array([0.0, 0.3, 1.0, 1.6, 2.0, 3.1]), np.array([0.2, -0.1, 0.5, 0.4, 1.1, 0.0])
    s = SimmSpline(xs, ys)
    left, right = np.polyfit(xs[:4], ys[:4], 3)[0], np.polyfit(xs[-4:], ys[-4:], 3)[0]
    d = s.coefficients[:, 3]
    assert d[0] == pytest.approx(left, rel=1e-12) and d[-1] == pytest.approx(right, rel=1e-12)
    for k in xs[1:-1]:  # C2 at the interior knots
        below, above = s.evaluate(k - 1e-9), s.evaluate(k + 1e-9)
        assert np.allclose(below, above, atol=1e-7)
    m = s.second_derivatives()
    assert m[0] != 0.0 and m[-1] != 0.0  # not a natural spline
    assert s.evaluate(3.5)[2] == 0.0 and s.evaluate(-0.5)[2] == 0.0


def test_constant_coupling_locks_the_coordinate():
    """A Constant coupling equals the tree with that joint's q fixed and its v, a zero."""
    full = _chain_model()
    cm = CoupledMultibody(full, [Coupling("j3", "j2", Constant(0.15))])
    mb = Multibody(full)
    rng = np.random.default_rng(4)
    qi, vi, ai = rng.normal(size=5), rng.normal(size=5), rng.normal(size=5)
    keep = [0, 1, 3, 4, 5]
    q = np.insert(qi, 2, 0.15)
    v, a = np.insert(vi, 2, 0.0), np.insert(ai, 2, 0.0)
    check(cm.crba(qi), mb.crba(q)[np.ix_(keep, keep)], "locked M")
    check(cm.rnea(qi, vi, ai), mb.rnea(q, v, a)[keep], "locked rnea")


def test_bad_couplings():
    full = leg_model()
    spline = SimmSpline(*KNEE_TY)
    with pytest.raises(UsageError, match="not in the model"):
        CoupledMultibody(full, [Coupling("knee_tz", "knee_angle", spline)])
    with pytest.raises(UsageError, match="itself"):
        CoupledMultibody(full, [Coupling("knee_ty", "knee_ty", spline)])
    with pytest.raises(UsageError, match="dependent twice"):
        CoupledMultibody(full, [Coupling("knee_ty", "knee_angle", spline),
                                Coupling("knee_ty", "hip_flexion", spline)])
    with pytest.raises(UsageError, match="itself dependent"):
        CoupledMultibody(full, [Coupling("knee_ty", "knee_angle", spline),
                                Coupling("knee_tx", "knee_ty", spline)])
    free = pin.buildSampleModelHumanoid()
    with pytest.raises(UsageError, match="one-degree-of-freedom"):
        CoupledMultibody(free, [Coupling(2, 1, LinearFunction(1.0))])
    with pytest.raises(UsageError, match="increase"):
        SimmSpline([0.0, 0.0, 1.0], [1.0, 2.0, 3.0])
    cm = CoupledMultibody(full, leg_couplings())
    with pytest.raises(UsageError, match="expected 2"):
        cm.crba(np.zeros(4))
