"""Oracle tests of the skeleton (Eq. 29) and the Eq. 35 ground reaction.

Oracles: assets/README.md §8a (JSON ``oracles.dynamics``: M(q), g(q), C(q, q̇) q̇ and the
whole-body COM at three configurations; ``oracles.ground_reaction_eq35``), §1 and §7 (segment and
anatomical angles of the standing posture). The symbolic (casadi) twin is checked against the
Pinocchio model at random states.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _oracles import DATA, REFERENCE, model, reference

from musclesim.model.musculotendon import isometric_tendon_force
from musclesim.model.skeleton import THETA1_0, joint_angles_from_segments

RTOL = 1e-9  # assets/README.md §8: M, g, C q̇ to 1e-9 relative

CASES = reference()["oracles"]["dynamics"]


def assert_rel(actual, expected, rtol=RTOL, what=""):
    """|actual − expected| ≤ rtol · max|expected| element-wise (relative to the array's scale)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    scale = np.max(np.abs(expected))
    err = np.max(np.abs(actual - expected)) / scale
    assert err <= rtol, f"{what}: relative error {err:.3g} > {rtol:g}\n{actual}\n{expected}"


def random_states(n: int, seed: int = 1):
    """Random states in the countermovement-jump box, tendon forces near isometric."""
    m = model()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = rng.uniform([-0.004, -0.4, -1.8, -0.1], [0.4, 0.5, 0.0, 1.4])
        qd = rng.uniform(-4, 4, m.nq)
        a = rng.uniform(0.02, 1.0, m.n_muscles)
        F = isometric_tendon_force(m.musculotendon_lengths(q), a, m.muscles)
        F = F * rng.uniform(0.8, 1.2, m.n_muscles)
        u = rng.uniform(0.0, 1.0, m.n_muscles)
        out.append((m.pack(q, qd, a, F), u))
    return out


def test_oracle_copy_matches_reference():
    path = REFERENCE / "default-model.json"
    if not path.is_file():
        pytest.skip(f"reference {path} not available")
    assert json.loads(path.read_text()) == json.loads(DATA.read_text())


@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_mass_matrix_gravity_coriolis_com(case):
    m = model()
    q = np.array(case["q_rad"])
    assert_rel(m.mass_matrix(q), case["M"], what="M")
    assert_rel(m.gravity(q), case["g"], what="g")
    qd = np.array(case["c_at_qd"]["qd"])
    assert_rel(m.coriolis(q, qd), case["c_at_qd"]["c"], what="C q̇")
    com = m.skeleton.center_of_mass(q)
    assert_rel(com[[0, 2]], case["com_xz"], what="COM")
    assert abs(com[1]) < 1e-15  # planar
    # Model.center_of_mass(x) uses the same skeleton: check it too
    x = m.pack(q, qd, np.full(m.n_muscles, 0.05), np.zeros(m.n_muscles))
    assert_rel(m.center_of_mass(x)[0], case["com_xz"], what="Model.center_of_mass")


def test_mass_matrix_symmetric_positive_definite():
    m = model()
    for x, _ in random_states(5):
        M = m.mass_matrix(m.unpack(x).q)
        assert np.array_equal(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_aba_matches_crba_rnea_solve():
    m = model()
    sk = m.skeleton
    rng = np.random.default_rng(7)
    for x, _ in random_states(6):
        s = m.unpack(x)
        tau = rng.uniform(-300, 300, m.nq)
        qdd_aba = sk.forward_dynamics(s.q, s.qd, tau)
        qdd_solve = np.linalg.solve(sk.mass_matrix(s.q), tau - sk.nonlinear_effects(s.q, s.qd))
        assert_rel(qdd_aba, qdd_solve, what="ABA vs CRBA/RNEA")
        assert_rel(sk.inverse_dynamics(s.q, s.qd, qdd_aba), tau, what="RNEA(ABA) = τ")


def test_ground_reaction_eq35_oracle():
    """Eq. 35 at C3: F_v = Σ mᵢ(z̈_ci + g), F_h = Σ mᵢ ẍ_ci from the COM acceleration, and τ."""
    m = model()
    o = reference()["oracles"]["ground_reaction_eq35"]
    q, qd, qdd = (np.array(o[k]) for k in ("q", "qd", "qdd"))
    _, _, acom = m.skeleton.center_of_mass(q, qd, qdd)
    Fh = m.total_mass * acom[0]
    Fv = m.total_mass * (acom[2] + m.description.gravity)
    # the oracle values are printed to 9 significant figures (rounding error ≤ 6e-10 relative)
    assert Fv == pytest.approx(o["Fv"], rel=2e-9)
    assert Fh == pytest.approx(o["Fh"], rel=2e-9)
    tau = m.skeleton.inverse_dynamics(q, qd, qdd)
    assert_rel(tau, o["tau_inverse_dynamics"], rtol=2e-9, what="τ = M q̈ + C q̇ + g")
    # same through M, C q̇, g separately
    tau2 = m.mass_matrix(q) @ qdd + m.coriolis(q, qd) + m.gravity(q)
    assert_rel(tau2, o["tau_inverse_dynamics"], rtol=2e-9, what="M q̈ + C q̇ + g")


def test_model_ground_reaction_equals_hinge_force():
    """Model.ground_reaction (Eq. 35, COM sums) vs Newton–Euler: Pinocchio's MTP joint force.

    With the heel up (q_mtp > 0, spring idle) the whole ground force goes through the hinge.
    """
    import pinocchio as pin

    m = model()
    pm = m.skeleton.model
    data = pm.createData()
    for x, _ in random_states(4, seed=3):
        x = x.copy()
        x[m.contact_index] = abs(x[m.contact_index]) + 0.05  # heel up
        s = m.unpack(x)
        qdd = m.accelerations(x)
        pin.rnea(pm, data, s.q, s.qd, qdd)
        jid = m.contact_index + 1
        pin.forwardKinematics(pm, data, s.q)  # rnea leaves oMi alone; data.f is in joint axes
        f_world = data.oMi[jid].rotation @ data.f[jid].linear  # force ground → foot, world axes
        grf = m.ground_reaction(x)
        assert_rel(grf, f_world[[0, 2]], rtol=1e-9, what="GRF vs MTP hinge force")


def test_segment_space_dynamics():
    """A = Pᵀ M P symmetric positive definite; B θ̇² equals the velocity term for any θ̇; C."""
    m = model()
    rng = np.random.default_rng(11)
    P = m.segment_map
    for x, _ in random_states(4, seed=5):
        q = m.unpack(x).q
        A, B, C = m.segment_space_dynamics(q)
        assert_rel(A, P.T @ m.mass_matrix(q) @ P, rtol=1e-14, what="A")
        assert np.allclose(A, A.T, rtol=0, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(0.5 * (A + A.T)) > 0)
        assert_rel(C, -P.T @ m.gravity(q), rtol=1e-14, what="C")
        for _ in range(3):
            thd = rng.uniform(-5, 5, m.nq)
            qd = P @ thd
            assert_rel(B @ thd**2, -P.T @ m.coriolis(q, qd), what="B θ̇² vs −Pᵀ C(q, q̇) q̇")
            # the paper's Eq. 29 in θ: A θ̈ = B θ̇² + C + Pᵀ τ
            tau = rng.uniform(-100, 100, m.nq)
            thdd = np.linalg.solve(P, m.skeleton.forward_dynamics(q, qd, tau))
            assert_rel(A @ thdd, B @ thd**2 + C + P.T @ tau, what="Eq. 29 in segment angles")


def test_segment_map_matches_segment_angles():
    m = model()
    q = np.array([0.1, -0.2, -0.7, 0.4])
    dq = np.array([1e-3, -2e-3, 3e-3, 5e-4])
    dth = m.segment_angles(q + dq) - m.segment_angles(q)
    assert np.allclose(m.segment_map @ dth, dq, rtol=0, atol=1e-15)


def test_angle_conversions_standing():
    """§1/§7: θ1..θ4 = 18.515, 100.840, 81.841, 96.841°; anatomical 97.674/161.0/165.0°."""
    m = model()
    ref = reference()
    ss = ref["standing_initial_state"]
    q = np.array(ss["q_rad"])
    th = np.rad2deg(m.segment_angles(q))
    exp = ss["paper_angles_deg"]
    # Printed to 3 decimals. The reference's θ2 = 100.840 is 0.0007° below the value its own
    # definitions give, θ2 = 90° + q0 + q1 = 90 − 0.15932 + 11 = 100.84068° (and θ3 = θ2 − 19° =
    # 81.841 as printed), so θ2 gets a tolerance of 1e-3° and the others half a unit (5e-4°).
    expected = np.array([exp[k] for k in ("theta1", "theta2", "theta3", "theta4")])
    assert np.all(np.abs(th - expected) <= [5e-4, 1e-3, 5e-4, 5e-4]), (th, expected)
    assert th[1] == pytest.approx(90 + np.rad2deg(q[0] + q[1]), abs=1e-12)
    assert th[2] == pytest.approx(th[1] - 19.0, abs=1e-9)
    anat = np.rad2deg(m.anatomical_angles(q))
    np.testing.assert_allclose(anat, [exp["ankle"], exp["knee"], exp["hip"]], rtol=0, atol=5e-4)
    # round trip
    np.testing.assert_allclose(joint_angles_from_segments(m.segment_angles(q), m._theta1_0), q,
                               rtol=0, atol=1e-15)


def test_angle_conventions_reference_pose():
    """§1: θ1(0) = atan(0.04468/0.13220) = 18.6739°; at q = 0 ankle 108.6739°, knee = hip = 180°."""
    m = model()
    th10 = reference()["conventions"]["paper_angles"]["theta1_0_deg"]
    assert np.rad2deg(m._theta1_0) == pytest.approx(th10, rel=1e-12)
    assert np.rad2deg(THETA1_0) == pytest.approx(th10, rel=1e-12)
    th = np.rad2deg(m.segment_angles(np.zeros(4)))
    np.testing.assert_allclose(th, [th10, 90, 90, 90], rtol=0, atol=1e-12)
    anat = np.rad2deg(m.anatomical_angles(np.zeros(4)))
    np.testing.assert_allclose(anat, [180 + th10 - 90, 180, 180], rtol=0, atol=1e-12)
    # anatomical = (108.6739° − q_ankle, 180° + q_knee, 180° − q_hip)
    q = np.deg2rad([3.0, 11.0, -19.0, 15.0])
    anat = np.rad2deg(m.anatomical_angles(q))
    np.testing.assert_allclose(anat, [180 + th10 - 90 - 11, 161, 165], rtol=0, atol=1e-12)


def test_symbolic_twin_matches_pinocchio():
    """casadi twin: M, g, rhs, GRF, COM vs the Pinocchio model at random states (1e-9 relative)."""
    m = model()
    S = m.symbolic
    for x, u in random_states(8, seed=2):
        s = m.unpack(x)
        assert_rel(np.asarray(S.mass_matrix(s.q)), m.mass_matrix(s.q), what="twin M")
        assert_rel(np.asarray(S.gravity(s.q)).ravel(), m.gravity(s.q), what="twin g")
        f_num = m.rhs(0.0, x, u)
        f_sym = S.rhs_numpy(0.0, x, u)
        for block, sl in m.slices.items():
            assert_rel(f_sym[sl], f_num[sl], what=f"twin rhs {block}")
        assert_rel(np.asarray(S.grf(x)).ravel(), m.ground_reaction(x), what="twin GRF")
        pos, vel = (np.asarray(v).ravel() for v in S.com(x))
        c, v = m.center_of_mass(x)
        assert_rel(pos, c, what="twin COM")
        assert_rel(vel, v, what="twin COM velocity")


def test_symbolic_twin_heel_spring_active():
    """Twin vs model with the heel down (spring loaded, damper on) at the standing state."""
    m = model()
    x = m.standing_state().copy()
    # heel moving down (spring and damper both push), the other joints moving too
    x[m.slices["qdot"]] = [-0.02, 0.5, -0.8, 0.6]
    u = np.full(m.nu, 0.3)
    f_num, f_sym = m.rhs(0.0, x, u), m.symbolic.rhs_numpy(0.0, x, u)
    assert m.heel_torque(m.unpack(x).q, m.unpack(x).qd)[m.contact_index] > 55.0
    for block, sl in m.slices.items():
        assert_rel(f_sym[sl], f_num[sl], what=f"twin rhs {block}")
