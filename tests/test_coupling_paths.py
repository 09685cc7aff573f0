"""CoupledMultibody.aba on numpy, casadi SX and casadi MX agree to round-off, on a badly
scaled spline-coupled model, with the knee at and next to the splines' knots and past their
ends.

The model is a planar jumper (pelvis translations and tilt, a trunk, two legs of hip, knee,
ankle and toes) whose knees translate by gait2392's SimmSplines of the knee angle, as in
OpenSim's gait models. Its reduced mass matrix mixes 75 kg translations with 3e-4 kg m² toe
rotations: cond(M_i) = 3.8e5, while the diagonally scaled D^-1/2 M_i D^-1/2 has 2.7e2.
casadi's ``solve`` on SX is modified Gram-Schmidt QR, x = R⁻¹ (Qᵀ b), which is not
scale-invariant: before the SX path got its own LTDL factorisation, its accelerations here
were off by 1.8e-11 relative (OpenSim's DynamicJumperModel: 1e-10..4.4e-10 absolute with
|a| ~10), while φ(q_i), G and Ġ v_i (the spline branches) were bit-identical on both paths
and numpy's LU was within 2.4e-15 of the exact solution; now SX and MX are within 2.5e-15 of
numpy. The reference is the exact (rational) solution of the numpy path's
M_i a_i = τ_i - h_i; errors are max|x - ref| / max(1, max|ref|).
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from test_coupling import KNEE_TX, KNEE_TY  # gait2392's knee translations (x, y)

from musclesim.multibody.coupling import CoupledMultibody, Coupling, SimmSpline

TOL = 1e-13


def _body(mass, com, izz, ixx=None) -> pin.Inertia:
    ixx = izz if ixx is None else ixx
    return pin.Inertia(mass, np.asarray(com, float), np.diag([ixx, 0.5 * ixx + 1e-5, izz]))


def jumper_model() -> pin.Model:
    m = pin.Model()
    m.gravity = pin.Motion(np.array([0.0, -9.80665, 0.0]), np.zeros(3))
    X = lambda x, y: pin.SE3(np.eye(3), np.array([x, y, 0.0]))  # noqa: E731
    tx = m.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "pelvis_tx")
    ty = m.addJoint(tx, pin.JointModelPY(), pin.SE3.Identity(), "pelvis_ty")
    pelvis = m.addJoint(ty, pin.JointModelRZ(), pin.SE3.Identity(), "pelvis_tilt")
    m.appendBodyToJoint(pelvis, _body(11.8, [-0.07, 0.0, 0.0], 0.1), pin.SE3.Identity())
    for side, z in (("r", 0.08), ("l", -0.08)):
        at_hip = pin.SE3(np.eye(3), np.array([-0.07, -0.07, z]))
        hip = m.addJoint(pelvis, pin.JointModelRZ(), at_hip, f"hip_{side}")
        m.appendBodyToJoint(hip, _body(9.3, [0.0, -0.17, 0.0], 0.14), pin.SE3.Identity())
        ktx = m.addJoint(hip, pin.JointModelPX(), X(0.0, 0.0), f"knee_tx_{side}")
        kty = m.addJoint(ktx, pin.JointModelPY(), pin.SE3.Identity(), f"knee_ty_{side}")
        knee = m.addJoint(kty, pin.JointModelRZ(), pin.SE3.Identity(), f"knee_{side}")
        m.appendBodyToJoint(knee, _body(3.7, [0.0, -0.19, 0.0], 0.05), pin.SE3.Identity())
        ankle = m.addJoint(knee, pin.JointModelRZ(), X(0.0, -0.43), f"ankle_{side}")
        m.appendBodyToJoint(ankle, _body(1.25, [0.1, -0.03, 0.0], 0.004), pin.SE3.Identity())
        toes = m.addJoint(ankle, pin.JointModelRZ(), X(0.18, -0.002), f"toes_{side}")
        m.appendBodyToJoint(toes, _body(0.2, [0.03, 0.006, 0.0], 1e-4), pin.SE3.Identity())
    trunk = m.addJoint(pelvis, pin.JointModelRZ(), X(-0.1, 0.08), "lumbar")
    m.appendBodyToJoint(trunk, _body(34.2, [-0.03, 0.32, 0.0], 1.5), pin.SE3.Identity())
    return m


def jumper() -> CoupledMultibody:
    couplings = []
    for side in ("r", "l"):
        couplings += [Coupling(f"knee_tx_{side}", f"knee_{side}", SimmSpline(*KNEE_TX)),
                      Coupling(f"knee_ty_{side}", f"knee_{side}", SimmSpline(*KNEE_TY))]
    return CoupledMultibody(jumper_model(), couplings)


def states(cm: CoupledMultibody) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random states whose knee angles sit on a knot, one ulp or 1e-9 either side of it, on an
    end knot or past it (where the splines are their tangent lines)."""
    rng = np.random.default_rng(3)
    names = cm.independent_joints
    kr, kl = names.index("knee_r"), names.index("knee_l")
    knots = sorted(set(KNEE_TX[0]) | set(KNEE_TY[0]))
    knees = []
    for x in knots:
        knees += [x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf), x - 1e-9, x + 1e-9]
    knees += [-2.6, -2.0944 - 1e-9, 2.0944 + 1e-9, 2.5]
    out = []
    for k, knee in enumerate(knees):
        q = rng.uniform(-1.2, 1.2, cm.nq)
        q[names.index("pelvis_tx")], q[names.index("pelvis_ty")] = 0.3, 0.95
        q[kr] = knee
        q[kl] = knees[(7 * k + 3) % len(knees)]
        out.append((q, rng.normal(scale=2.0, size=cm.nv)))
    return out


def _rel(x, ref) -> float:
    x, ref = np.asarray(x, float).ravel(), np.asarray(ref, float).ravel()
    return float(np.max(np.abs(x - ref)) / max(1.0, np.max(np.abs(ref))))


def _exact_solve(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The exact solution (rounded once) of M x = r for the float entries of M and r."""
    n = r.size
    A = [[Fraction(float(M[i, j])) for j in range(n)] + [Fraction(float(r[i]))] for i in range(n)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(A[i][k]))
        A[k], A[p] = A[p], A[k]
        for i in range(k + 1, n):
            f = A[i][k] / A[k][k]
            if f:
                A[i] = [a - f * b for a, b in zip(A[i], A[k], strict=True)]
    x = [Fraction(0)] * n
    for i in reversed(range(n)):
        x[i] = (A[i][n] - sum(A[i][j] * x[j] for j in range(i + 1, n))) / A[i][i]
    return np.array([float(v) for v in x])


@pytest.fixture(scope="module")
def model():
    cm = jumper()
    out = {"cm": cm, "states": states(cm)}
    for cls in (ca.SX, ca.MX):
        q, v, tau = cls.sym("q", cm.nq), cls.sym("v", cm.nv), cls.sym("tau", cm.nv)
        out[cls.__name__] = {
            "aba": ca.Function("aba", [q, v, tau], [cm.aba(q, v, tau)]),
            "state": ca.Function("state", [q, v], [cm.configuration(q), cm.coupling_jacobian(q),
                                                   cm.coupling_bias(q, v)]),
        }
    return out


def test_the_model_is_badly_scaled(model):
    """What makes the solve sensitive: cond(M_i) ≈ 3.8e5, nearly all of it scaling."""
    cm = model["cm"]
    M = np.asarray(cm.crba(model["states"][0][0]), float)
    s = 1.0 / np.sqrt(np.diag(M))
    assert np.linalg.cond(M) > 1e5
    assert np.linalg.cond(M * np.outer(s, s)) < 1e3


@pytest.mark.parametrize("cls", ["SX", "MX"])
def test_spline_branches_agree(model, cls):
    """φ(q_i), G and Ġ v_i: the same spline piece on both paths, at and next to every knot."""
    cm, f = model["cm"], model[cls]["state"]
    for q, v in model["states"]:
        phi, G, bias = (np.asarray(x, float) for x in f(q, v))
        assert np.array_equal(phi.ravel(), np.asarray(cm.configuration(q), float))
        assert np.array_equal(G, np.asarray(cm.coupling_jacobian(q), float))
        assert np.array_equal(bias.ravel(), np.asarray(cm.coupling_bias(q, v), float))


@pytest.mark.parametrize("cls", ["SX", "MX"])
def test_aba_paths_agree(model, cls):
    """casadi's aba and numpy's aba are within 1e-13 of each other and of the exact solution
    of the numpy path's system M_i a_i = τ_i - h_i."""
    cm, f = model["cm"], model[cls]["aba"]
    rng = np.random.default_rng(4)
    worst = {"casadi-numpy": 0.0, "casadi-exact": 0.0, "numpy-exact": 0.0}
    for q, v in model["states"]:
        tau = rng.normal(scale=5.0, size=cm.nv)
        a_np = np.asarray(cm.aba(q, v, tau), float)
        a_ca = np.asarray(f(q, v, tau), float).ravel()
        M = np.asarray(cm.crba(q), float)
        a_ex = _exact_solve(M, tau - np.asarray(cm.nonlinear_effects(q, v), float))
        for key, err in (("casadi-numpy", _rel(a_ca, a_np)), ("casadi-exact", _rel(a_ca, a_ex)),
                         ("numpy-exact", _rel(a_np, a_ex))):
            worst[key] = max(worst[key], err)
    assert max(worst.values()) <= TOL, worst
