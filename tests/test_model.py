"""Oracle and physics tests of the assembled model (Eqs. 29–32, 35).

* Standing initial state vs assets/README.md §7 (JSON ``standing_initial_state``).
* Energy conservation of the passive skeleton (no muscles, no heel spring), RK4.
* A 1 s forward simulation of the full model at the excitation holding a = 0.05 stays physical.
* Isometric torque–angle tables and peaks of §8c (JSON ``oracles.torque_angle``) and the strength
  calibration of §5 (JSON ``strength_calibration``), both procedures, from the nominal F0.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from _oracles import model, reference

import musclesim as ms
from musclesim.model import strength
from musclesim.model.equilibrium import standing_state
from musclesim.model.musculotendon import fibre_state, tendon_force_rate_dF

SS = reference()["standing_initial_state"]
TA = reference()["oracles"]["torque_angle"]
CAL = reference()["strength_calibration"]
REL = 1e-6  # assets/README.md §8: torque–angle and standing state to 1e-6 relative
U_HOLD = SS["excitation_holding_a_0p05"]  # Eq. 32 steady state a_ss(u) = 0.05


def rel_err(actual, expected) -> float:
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    return float(np.max(np.abs(actual - expected) / np.abs(expected)))


# --- standing state (§7) ------------------------------------------------------------------
@cache
def standing():
    return standing_state(model())


def test_standing_state_matches_reference():
    m = model()
    st = standing()
    assert rel_err(st.q, SS["q_rad"]) < REL
    assert np.all(st.x[m.slices["qdot"]] == 0.0)
    a_ref = [SS["muscles"][n]["a"] for n in m.muscle_names]
    F_ref = [SS["muscles"][n]["FT"] for n in m.muscle_names]
    assert rel_err(st.activations, a_ref) < REL
    assert rel_err(st.tendon_forces, F_ref) < REL
    assert set(st.biarticular) == {"GAS", "RF", "HAMS"}
    # fibre state of every muscle (l_MT, lM/lM0, cos α)
    l_mt = m.musculotendon_lengths(st.q)
    _, _, cos_a, l_norm = fibre_state(st.tendon_forces, l_mt, m.muscles)
    for i, n in enumerate(m.muscle_names):
        ref = SS["muscles"][n]
        assert rel_err(l_mt[i], ref["lMT"]) < REL, n
        assert rel_err(l_norm[i], ref["lM_norm"]) < REL, n
        assert rel_err(cos_a[i], ref["cos_alpha"]) < REL, n
    # the model's public entry point gives the same state
    np.testing.assert_array_equal(m.standing_state(), st.x)


def test_standing_state_is_an_equilibrium():
    """GRF = body weight, no fore-aft force, residual accelerations < 1e-6 rad/s², torques."""
    m = model()
    st = standing()
    assert m.body_weight == pytest.approx(SS["body_weight"], rel=1e-12)  # 78 kg × 9.81
    Fh, Fv = m.ground_reaction(st.x)
    assert Fv == pytest.approx(765.18, rel=1e-9)
    assert abs(Fh) < 1e-6
    assert np.max(np.abs(m.accelerations(st.x))) < 1e-6
    assert st.residual_acceleration < 1e-6
    g = m.gravity(st.q)
    assert rel_err(g, SS["generalized_gravity_g"]) < REL
    tau_m = m.muscle_torques(st.q, st.tendon_forces)
    np.testing.assert_allclose(tau_m, SS["muscle_generalized_forces_both_legs"], rtol=REL,
                               atol=1e-9)
    assert st.heel_torque == pytest.approx(SS["heel_spring_torque"], rel=REL)
    assert m.heel_torque(st.q, np.zeros(m.nq))[m.contact_index] == pytest.approx(
        SS["heel_spring_torque"], rel=REL)
    com, vcom = m.center_of_mass(st.x)
    assert rel_err(com, SS["com_xz"]) < REL
    assert np.all(vcom == 0.0)
    # tendon states are at rest: dF_T/dt = 0 (isometric) at the standing excitation
    xdot = m.rhs(0.0, st.x, np.full(m.nu, U_HOLD))
    F_scale = np.abs(st.tendon_forces) * 1e-6
    assert np.all(np.abs(xdot[m.slices["tendon_force"]]) < F_scale * 1e3)  # < 1e-3 F per s


def test_excitation_holding_standing_activation():
    """Eq. 32: u = 0.0347665 holds a = 0.05 (a_ss(0.05) = 0.0638 ≠ 0.05, §7)."""
    m = model()
    rate = m.activation.rate(np.array([0.05]), np.array([U_HOLD]))
    assert abs(rate[0]) < 1e-5  # U_HOLD printed to 6 significant figures: |∂ȧ/∂u| ≈ 7 1/s
    assert m.activation.rate(np.array([0.05]), np.array([0.05]))[0] == pytest.approx(0.1, abs=1e-3)


def test_tendon_state_stiffness_at_standing():
    """§6: ∂(dF_T/dt)/∂F_T at the standing state, e.g. −5767 s⁻¹ for GMAX (4 figures)."""
    m = model()
    st = standing()
    lam = tendon_force_rate_dF(st.tendon_forces, m.musculotendon_lengths(st.q),
                               np.zeros(m.n_muscles), st.activations, m.muscles)
    ref = SS["tendon_state_eigen_per_s"]
    # Ours is the exact partial (analytic, = central differences to 1e-6). The reference values
    # are 0.03–0.2 % larger in magnitude, as a one-sided difference with a ~0.3 N step gives
    # (GMAX: exact −5755.2, reference −5767): hence 3e-3.
    for i, n in enumerate(m.muscle_names):
        assert lam[i] == pytest.approx(ref[n], rel=3e-3), n
    from musclesim.model.musculotendon import tendon_force_rate

    l_mt, z = m.musculotendon_lengths(st.q), np.zeros(m.n_muscles)
    h = 1e-3
    fd = (tendon_force_rate(st.tendon_forces + h, l_mt, z, st.activations, m.muscles)
          - tendon_force_rate(st.tendon_forces - h, l_mt, z, st.activations, m.muscles)) / (2 * h)
    np.testing.assert_allclose(lam, fd, rtol=1e-6)


# --- energy conservation of the passive skeleton ------------------------------------------
def test_passive_skeleton_conserves_energy():
    """No muscles, no spring: T + V constant under RK4 (dt = 0.1 ms) for 1 s of collapse."""
    m = model()
    sk = m.skeleton
    g = m.description.gravity

    def energy(q, qd):
        return 0.5 * qd @ sk.mass_matrix(q) @ qd + m.total_mass * g * sk.center_of_mass(q)[2]

    def f(y):
        q, qd = y[: m.nq], y[m.nq:]
        return np.concatenate([qd, sk.forward_dynamics(q, qd, np.zeros(m.nq))])

    y = np.concatenate([np.deg2rad([5.0, 15.0, -40.0, 30.0]), np.zeros(m.nq)])
    E0 = energy(y[: m.nq], y[m.nq:])
    dt, drift, T_max = 1e-4, 0.0, 0.0
    for _ in range(10000):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        E = energy(y[: m.nq], y[m.nq:])
        drift = max(drift, abs(E - E0))
        T_max = max(T_max, E - m.total_mass * g * sk.center_of_mass(y[: m.nq])[2])
    assert T_max > 0.5 * E0  # the chain really moves: most of V turns into T
    assert drift / E0 < 1e-6, f"energy drift {drift:.3g} J of {E0:.1f} J"


# --- forward simulation -------------------------------------------------------------------
def _check_physical(m, traj):
    s = m.slices
    X = traj.x
    assert np.all(np.isfinite(X))
    assert np.all(X[:, s["tendon_force"]] >= 0.0)
    a = X[:, s["activation"]]
    assert np.all(a > 0.0) and np.all(a <= 1.002)
    liftoff = "liftoff" in traj.events
    z0 = m.center_of_mass(X[0])[0][1]
    for x in X[::20]:
        Fh, Fv = m.ground_reaction(x)
        assert Fv >= 0.0 or liftoff
        com = m.center_of_mass(x)[0]
        assert -0.5 < com[0] < 0.5 and 0.2 < com[1] <= z0 + 1e-3, com
        origins_z = [T[2, 3] for T in m.skeleton.placements(m.unpack(x).q).values()]
        assert min(origins_z) > -1e-9  # joint centres stay above the ground


def test_forward_simulation_stays_physical():
    """1 s from standing at the excitation holding a = 0.05, RK4 at dt = 0.2 ms (ms.simulate with
    the Pinocchio rhs): finite, F_T ≥ 0, 0 < a ≤ 1.002, F_v ≥ 0, COM and joints in bounds. The
    body slowly collapses forward over the toes. Compared with a dt = 0.1 ms run of the symbolic
    twin: near the end GAS nears slack, its tendon state stiffens to ≈ −2.1e4 s⁻¹ (RK4 limit
    2.785/|λ| ≈ 0.13 ms), and at 0.2 ms the slack hold of ms.simulate catches its overshoots;
    the two runs still agree to 0.1° and 1 mm.
    """
    m = model()
    x0 = m.standing_state()
    traj = ms.simulate(m, x0, U_HOLD, 1.0, dt=2e-4)
    assert traj.t[-1] == pytest.approx(1.0) or "liftoff" in traj.events
    _check_physical(m, traj)
    fine = ms.simulate(m, x0, U_HOLD, 1.0, dt=1e-4, rhs=m.symbolic.rhs_numpy, record_every=10)
    _check_physical(m, fine)
    assert traj.t[-1] == pytest.approx(fine.t[-1])
    q, q_fine = m.unpack(traj.x[-1]).q, m.unpack(fine.x[-1]).q
    assert np.max(np.abs(np.rad2deg(q - q_fine))) < 0.1
    c, c_fine = m.center_of_mass(traj.x[-1])[0], m.center_of_mass(fine.x[-1])[0]
    assert np.max(np.abs(c - c_fine)) < 1e-3
    # it did something: the knee flexes, the COM drops
    assert c[1] < m.center_of_mass(x0)[0][1] - 0.1


def test_forward_simulation_numpy_and_symbolic_rhs_agree():
    """ms.simulate with the Pinocchio rhs and with the symbolic twin's rhs: same trajectory."""
    m = model()
    x0 = m.standing_state()
    a = ms.simulate(m, x0, U_HOLD, 0.2, dt=2e-4)
    b = ms.simulate(m, x0, U_HOLD, 0.2, dt=2e-4, rhs=m.symbolic.rhs_numpy)
    scale = np.maximum(np.abs(a.x).max(axis=0), 1e-3)
    assert np.max(np.abs(a.x - b.x) / scale) < 1e-8


# --- torque–angle curves (§8c) and strength calibration (§5) -------------------------------
def test_extensor_groups_from_moment_arm_signs():
    groups = strength.extensor_groups(model())
    assert {j: set(g) for j, g in groups.items()} == {
        j: set(g) for j, g in CAL["extensor_groups"].items()}
    assert {j: set(g) for j, g in strength.DEFAULT_GROUPS.items()} == {
        j: set(g) for j, g in CAL["extensor_groups"].items()}


@pytest.mark.parametrize("joint", ["ankle", "knee", "hip"])
def test_torque_angle_table(joint):
    """§8c: F_T per muscle and total / passive / active torque per row, 1e-6 relative."""
    m = model()
    o = TA[joint]
    rows = o["rows"]
    curve = strength.torque_angle_curve(m, joint, [r["angle_deg"] for r in rows])
    assert set(curve.muscles) == set(o["extensors"])
    for k, r in enumerate(rows):
        for key, got in (("total", curve.total[k]), ("passive", curve.passive[k]),
                         ("active", curve.active[k])):
            # passive torques of 0 print as ±0.000: 1 µN m absolute floor
            assert abs(got - r[key]) <= REL * abs(r[key]) + 1e-6, (joint, r["angle_deg"], key)
        for name, F in r["tendon_force"].items():
            assert abs(curve.force(name)[k] - F) <= REL * F, (joint, r["angle_deg"], name)
    # the other joints sit at the reference pose
    others = [i for i in range(m.nq) if i != m.joint_index[joint]]
    assert np.all(curve.q[:, others] == 0.0)


@pytest.mark.parametrize("joint", ["ankle", "knee", "hip"])
def test_peak_active_torque_final_set(joint):
    """§8c peaks of the final F0 set (JSON per_joint_peaks: 390.0084 at 7.730341°, ...)."""
    peak = strength.peak_active_torque(model(), joint)
    ref = CAL["per_joint_peaks"][joint]
    assert peak.torque == pytest.approx(ref["torque"], abs=1e-4)
    # the peak is flat (|T''| ≈ 0.6 N m/deg² at the ankle): solver noise moves it ~1e-4°
    assert peak.angle_deg == pytest.approx(ref["angle_deg"], abs=2e-3)
    assert peak.torque == pytest.approx(TA[joint]["peak"]["active"], abs=0.005)
    assert peak.angle_deg == pytest.approx(TA[joint]["peak"]["angle_deg"], abs=0.005)


def test_torque_scales_with_F0():
    """k_T ∝ F0, so the isometric torque scales exactly with a common F0 factor (§5)."""
    m = model()
    m2 = m.with_muscle_forces(1.7 * m.muscles.F0)
    c1 = strength.torque_angle_curve(m, "knee", [0.0, 40.0, 90.0])
    c2 = strength.torque_angle_curve(m2, "knee", [0.0, 40.0, 90.0])
    np.testing.assert_allclose(c2.active, 1.7 * c1.active, rtol=1e-9)
    np.testing.assert_allclose(c2.passive, 1.7 * c1.passive, rtol=1e-9, atol=1e-9)


@cache
def calibration(procedure: str) -> strength.Calibration:
    return strength.calibrate_strength(model(), procedure=procedure)


@pytest.mark.parametrize("procedure", ["per_joint", "paper"])
def test_calibration_reproduces_F0_tables(procedure):
    """§5: the calibrated F0 (rounded to 1 N) from the nominal column of muscles.csv."""
    m = model()
    cal = calibration(procedure)
    nominal = {r.name: r.F0_nominal for r in m.description.muscles}
    assert cal.F0_nominal.tolist() == [nominal[n] for n in m.muscle_names]
    expected = CAL["per_joint_F0" if procedure == "per_joint" else "paper_procedure_F0"]
    assert cal.F0_by_name() == expected
    if procedure == "per_joint":  # the recommended set is the shipped F0 column
        assert cal.F0.tolist() == m.muscles.F0.tolist()


@pytest.mark.parametrize("procedure", ["per_joint", "paper"])
def test_calibration_factors_and_peaks(procedure):
    cal = calibration(procedure)
    for j, ref in CAL["nominal_peaks"].items():
        assert cal.nominal_peaks[j].torque == pytest.approx(ref["torque"], abs=1e-4)
        assert cal.nominal_peaks[j].angle_deg == pytest.approx(ref["angle_deg"], abs=2e-3)
    if procedure == "per_joint":
        factors, peaks = CAL["per_joint_factors"], CAL["per_joint_peaks"]
    else:
        factors = {j: CAL["paper_procedure_factor"] for j in ("ankle", "knee", "hip")}
        peaks = CAL["paper_procedure_peaks"]
    for j in ("ankle", "knee", "hip"):
        assert cal.factors[j] == pytest.approx(factors[j], abs=1e-6)
        assert cal.peaks[j].torque == pytest.approx(peaks[j]["torque"], abs=1e-4)
        assert cal.peaks[j].angle_deg == pytest.approx(peaks[j]["angle_deg"], abs=2e-3)


def test_calibration_rejects_unknown_procedure():
    with pytest.raises(ValueError, match="procedure"):
        strength.calibrate_strength(model(), procedure="average")
