"""musclesim.exchange.osim_system (a real OpenSim model as xdot = f(x, u)) against oracles:
the readers that are verified against OpenSim 4.6 (paths: moment arms; muscles: the rigid-tendon
equilibrium), Newton's laws at a static equilibrium, ABA against RNEA, OpenSim's activation law
away from its switch, and the Radau interval check on an exact simulation."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from musclesim.errors import UsageError
from musclesim.exchange.osim_system import CoordinateActuator, OsimSystem
from musclesim.tasks.gait_model.model import MODEL_FILE, foot_contacts, gait_system
from musclesim.tasks.gait_model.squat import standing


@pytest.fixture(scope="module")
def system() -> OsimSystem:
    return gait_system()


@pytest.fixture(scope="module")
def stand(system):
    return standing(system)


def _postures(system, seed: int, n: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.zeros(system.nq)
        for k, c in enumerate(system.coordinate_names):
            if c == "pelvis_ty":
                q[k] = 0.9
            elif c != "pelvis_tx":
                q[k] = rng.uniform(-0.5, 0.5) if not c.startswith("knee") else \
                    rng.uniform(-1.2, 0.0)
        out.append(q)
    return out


def test_muscle_torques_are_moment_arms_times_the_readers_rigid_tendon_force(system):
    """At rest (v = 0) each tendon force equals the reader's rigid-tendon equilibrium (the
    OpenSim-checked Millard model with ignore_tendon_compliance) with the file's curves, and
    the generalised muscle forces equal Rᵀ F with the reader's moment arms."""
    file_curves = OsimSystem(MODEL_FILE, curves="file")
    x, u = ca.SX.sym("x", len(file_curves.state_names)), ca.SX.sym("u", 18)
    q, v, a = file_curves.split(x)
    parts = file_curves.generalized_forces(q, v, a, u[18:])
    fn = ca.Function("f", [x], [parts["tendon_forces"], parts["muscles"]])
    rng = np.random.default_rng(3)
    for qk in _postures(system, 11):
        act = rng.uniform(0.02, 0.9, 18)
        F, tau = (np.asarray(o, float).ravel() for o in fn(file_curves.state(qk, None, act)))
        lmt = file_curves.paths.lengths(qk)
        arms = file_curves.paths.moment_arms(qk)
        for k, m in enumerate(file_curves.muscles):
            eq = m.variant(ignore_tendon_compliance=True).equilibrium(lmt[k], act[k])
            assert F[k] == pytest.approx(float(eq.tendon_force), rel=1e-10, abs=1e-9)
        np.testing.assert_allclose(tau, arms.T @ F, rtol=1e-10, atol=1e-8)


def test_static_equilibrium_obeys_newton(system, stand):
    """At the standing equilibrium the spheres carry the body weight (no other vertical
    external force), the horizontal forces vanish, ABA gives qdd = 0 where the residual was
    taken by RNEA, and both sides are equal."""
    assert np.abs(stand.residual).max() < 1e-6
    o = system.outputs(stand.state, stand.control)
    F = o["contact_forces"]
    assert F[:, 1].sum() == pytest.approx(system.weight, rel=1e-9)
    assert np.abs(F[:, 0]).max() < 1e-9 * system.weight
    xdot = system.rhs(stand.state, stand.control)
    assert np.abs(xdot[system.nq:2 * system.nq]).max() < 1e-7
    for right, left in system.mirror_pairs():
        i = [*system.coordinate_names, *system.muscle_names].index(right)
        j = [*system.coordinate_names, *system.muscle_names].index(left)
        vals = np.r_[stand.state[:system.nq], stand.control[:18]]
        assert vals[i] == pytest.approx(vals[j], abs=1e-8)


def test_equilibrium_stays_put_in_a_simulation(system, stand):
    traj = system.simulate(stand.state, stand.control, 0.2, samples=21)
    assert np.abs(traj.x - stand.state).max() < 1e-7


def test_aba_accelerations_balance_rnea(system):
    """xdot's accelerations solve M qdd = tau - h: RNEA at (q, v, qdd) gives back tau."""
    cm = system.skeleton.coupled()
    rng = np.random.default_rng(5)
    x = ca.SX.sym("x", len(system.state_names))
    q, v, a = system.split(x)
    parts = system.generalized_forces(q, v, a, ca.DM.zeros(1, 1))
    tau_fn = ca.Function("tau", [x], [parts["muscles"] + parts["contact"]])
    for qk in _postures(system, 7, 3):
        xk = system.state(qk, rng.normal(0, 0.5, system.nq), rng.uniform(0, 1, 18))
        qdd = system.rhs(xk, np.zeros(19))[system.nq:2 * system.nq]
        tau = np.asarray(tau_fn(xk), float).ravel()
        back = np.asarray(cm.rnea(qk, xk[system.nq:2 * system.nq], qdd), float).ravel()
        np.testing.assert_allclose(back, tau, rtol=1e-9, atol=1e-7 * np.abs(tau).max())


@pytest.mark.parametrize("e, a", [(0.9, 0.2), (0.6, 0.05), (0.05, 0.7), (0.1, 0.8)])
def test_activation_law_is_opensims_away_from_the_switch(system, e, a):
    """|e - a| >= 0.5: tanh(10 |e - a|) = 1 - 9e-5, so the smoothed law is OpenSim's first-order
    law (Millard/Thelen: tau_a (0.5 + 1.5 a) rising, tau_d / (0.5 + 1.5 a) falling)."""
    m = system.muscles[0]
    rate = float(system.activation_rate(ca.DM([a] * 18), ca.DM([e] * 18))[0])
    g = 0.5 + 1.5 * a
    exact = (e - a) / (m.activation_time_constant * g) if e > a else \
        (e - a) * g / m.deactivation_time_constant
    assert rate == pytest.approx(exact, rel=2e-4)


def test_interval_defects_of_an_exact_simulation_vanish_and_see_a_kick(system, stand):
    x0 = stand.state.copy()
    x0[system.nq] = 0.03  # pelvis forward speed
    traj = system.simulate(x0, stand.control, 0.1, samples=11, rtol=1e-10, atol=1e-12)
    iv = system.interval_defects(traj.t, traj.x, lambda t: stand.control, rtol=1e-10)
    assert iv["max_q"] < 1e-7 and iv["max_qdot"] < 1e-6
    X = traj.x.copy()
    X[5, system.coordinate_names.index("knee_angle_r")] += 1e-3
    iv = system.interval_defects(traj.t, X, lambda t: stand.control, rtol=1e-10)
    k = system.coordinate_names.index("knee_angle_r")
    D = iv["defects"]
    assert D[4, k] == pytest.approx(-1e-3, abs=1e-7)  # the interval that ends at the kick
    assert np.abs(np.delete(D, [4, 5], axis=0)[:, :system.nq]).max() < 1e-7
    assert iv["worst_q"]["state"] == "q/knee_angle_r" and iv["max_q"] >= 1e-3 - 1e-7


def test_bad_input_names_what_is_valid():
    with pytest.raises(UsageError, match="degroote2016, file"):
        OsimSystem(MODEL_FILE, curves="millard")
    with pytest.raises(UsageError, match="lumbar_extension"):
        OsimSystem(MODEL_FILE, actuators=[CoordinateActuator("lumbar_extensoin", 100.0)])
    bad = foot_contacts()[0]
    from dataclasses import replace
    sphere = replace(bad.sphere, frame="calcaneus_r")
    with pytest.raises(UsageError, match="calcn_r"):
        OsimSystem(MODEL_FILE, contacts=[replace(bad, sphere=sphere)])
    with pytest.raises(UsageError, match="optimal_force"):
        CoordinateActuator("lumbar_extension", -1.0)
    with pytest.raises(UsageError, match="coordinates"):
        gait_system().static_equilibrium(np.zeros(3))
    assert math.isfinite(gait_system().mass)


@pytest.fixture(scope="module")
def compliant_file() -> OsimSystem:
    return OsimSystem(MODEL_FILE, curves="file", tendon="compliant")


def test_compliant_fibres_at_rest_are_the_readers_equilibrium(compliant_file, system):
    """tendon='compliant' with the file's Millard curves: the fibre lengths at which every
    fibre rate vanishes (q fixed, speeds 0) are OsimMuscle.equilibrium's (checked against
    OpenSim's equilibrateMuscles to its 1e-8 F0 tolerance); the tendon force there is the
    reader's by the same lengths and curve."""
    s = compliant_file
    rng = np.random.default_rng(17)
    for qk in _postures(system, 23, 1):
        act = rng.uniform(0.02, 0.9, 18)
        lm = s.fiber_equilibrium(qk, act)
        lmt = s.paths.lengths(qk)
        for k, m in enumerate(s.muscles):
            eq = m.equilibrium(lmt[k], act[k])
            assert lm[k] == pytest.approx(float(eq.normalized_fiber_length), abs=1e-12)
        rates = np.asarray(s._fiber_rate_function(qk, act, lm), float).ravel()
        assert np.abs(rates).max() < 1e-9


def test_compliant_fibre_rate_balances_tendon_and_fibre(system):
    """Off equilibrium the fibre velocity v solves F_T(l_T) = F0 (a f_L f_V(v) + f_PE + beta
    v) cos(alpha): evaluated here in numpy from the curves (De Groote set), independently of
    the casadi root-finder."""
    from musclesim.model.curve_sets import DeGroote2016Curves

    s = OsimSystem(MODEL_FILE, tendon="compliant")
    c = DeGroote2016Curves()
    rng = np.random.default_rng(29)
    for qk in _postures(system, 31, 2):
        act = rng.uniform(0.05, 0.9, 18)
        lm = s.fiber_equilibrium(qk, act) * rng.uniform(0.97, 1.03, 18)
        x = s.state(qk, None, act, lm)
        rates = s.rhs(x, np.r_[act])[2 * s.nq + 18:]
        lmt = s.paths.lengths(qk)
        checked = 0
        for k, m in enumerate(s.muscles):
            l_m = lm[k] * m.optimal_fiber_length
            if l_m <= m.minimum_fiber_length * (1 + 1e-6):
                continue  # held at the minimum length: no balance to check
            cos_a = math.sqrt(1 - (m.parallelogram_height / l_m) ** 2)
            ft = float(c.tendon_force_length((lmt[k] - l_m * cos_a) / m.tendon_slack_length))
            v = rates[k] / m.max_contraction_velocity
            fibre = (act[k] * float(c.active_force_length(lm[k])) * float(c.force_velocity(v))
                     + float(c.passive_force_length(lm[k])) + m.fiber_damping * v) * cos_a
            assert abs(v) > 1e-4  # off equilibrium the fibre moves
            assert fibre == pytest.approx(ft, abs=1e-10)
            checked += 1
        assert checked >= 12


def test_compliant_standing_equilibrium_holds():
    s = gait_system(tendon="compliant")
    eq = standing(s)
    assert np.abs(eq.residual).max() < 1e-6
    assert s.outputs(eq.state, eq.control)["contact_forces"][:, 1].sum() == pytest.approx(
        s.weight, rel=1e-9)
    traj = s.simulate(eq.state, eq.control, 0.1, samples=11)
    assert np.abs(traj.x - eq.state).max() < 1e-7
    with pytest.raises(UsageError, match="rigid, compliant"):
        OsimSystem(MODEL_FILE, tendon="elastic")


def test_leg6dof9musc_thelen_muscles_and_the_coupled_patella():
    """The other published model: one leg, 9 Thelen2003Muscles, the patella coupled to the knee
    by a CoordinateCouplerConstraint (6 independent coordinates). With the file's curves the
    rigid-tendon forces at rest are F0 (a f_L + f_PE) cos(alpha) of the file's Thelen curves
    (f_V(0) = 1 whatever the activation); at speed they change; ABA balances RNEA."""
    from musclesim.model.curve_sets import Thelen2003Curves

    file = MODEL_FILE.parent / "leg6dof9musc.osim"
    s = OsimSystem(file, curves="file")
    assert s.nq == 6 and len(s.muscles) == 9
    rng = np.random.default_rng(41)
    q = np.array([0.0, 0.9, 0.05, 0.4, -0.7, 0.1])
    act = rng.uniform(0.05, 0.9, 9)
    x = ca.SX.sym("x", len(s.state_names))
    qs, vs, a_s = s.split(x)
    fn = ca.Function("f", [x], [s.muscle_forces(qs, vs, a_s)["tendon_forces"]])
    F = np.asarray(fn(s.state(q, None, act)), float).ravel()
    lmt = s.paths.lengths(q)
    for k, m in enumerate(s.muscles):  # rigid tendon at rest, from the file's curves
        along = lmt[k] - m.tendon_slack_length
        lm = float(np.hypot(m.parallelogram_height, along))
        ln = lm / m.optimal_fiber_length
        expected = m.max_isometric_force * (act[k] * float(m.curves.active_force_length(ln))
                                            + float(m.curves.passive_force_length(ln))) * (
            along / lm)
        assert F[k] == pytest.approx(expected, rel=1e-10)
    v = rng.normal(0, 1.0, 6)
    Fv = np.asarray(fn(s.state(q, v, act)), float).ravel()
    c = s.muscles[0].curves
    assert isinstance(c, Thelen2003Curves)
    assert not np.allclose(Fv, F)  # the speeds matter through f_V and the activation
    qdd = s.rhs(s.state(q, v, act), act)[6:12]
    tau = np.asarray(s.paths.moment_arms(q), float).T @ Fv
    back = np.asarray(s.skeleton.coupled().rnea(q, v, qdd), float).ravel()
    np.testing.assert_allclose(back, tau, rtol=1e-9, atol=1e-7 * np.abs(tau).max())


def test_smoothed_force_floor_converges_to_opensims_max(system):
    """The NLP's fibre-force floor (f + sqrt(f² + w²))/2 lies above max(f, 0) by at most w/2
    F0 (at f = 0) and tends to it as w → 0, at a fast-shortening state where some fibres are
    floored; w = 0 is the exact system."""
    x0 = system.state(_postures(system, 5, 1)[0], np.full(system.nq, 0.0), 0.3)
    x0[system.nq:2 * system.nq] = np.random.default_rng(4).normal(0, 5.0, system.nq)
    exact = system.outputs(x0)["tendon_forces"]
    assert (exact == 0.0).sum() >= 2  # fibres floored by the fast shortening
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    gaps = []
    for w in (1e-2, 1e-3, 1e-4):
        F = system.smoothed(w).outputs(x0)["tendon_forces"]
        gap = float(np.max((F - exact) / f0))
        assert 0.0 <= np.min(F - exact) + 1e-12 and gap <= w / 2 + 1e-12
        gaps.append(gap)
    assert gaps[0] > gaps[1] > gaps[2]
    assert system.smoothed(0.0).outputs(x0)["tendon_forces"] == pytest.approx(exact, abs=1e-9)


def _with_forces(tmp_path, forces_xml: str):
    """gait10dof18musc with extra ForceSet entries."""
    text = MODEL_FILE.read_text()
    i = text.index("<ForceSet")
    j = text.index("<objects>", i) + len("<objects>")
    out = tmp_path / "model.osim"
    out.write_text(text[:j] + forces_xml + text[j:])
    return out


def test_the_files_coordinate_actuators_are_read(tmp_path):
    f = _with_forces(tmp_path, """
        <CoordinateActuator name="lumbar_act">
            <coordinate>lumbar_extension</coordinate>
            <optimal_force>150</optimal_force>
            <min_control>-Inf</min_control>
            <max_control>0.5</max_control>
        </CoordinateActuator>""")
    s = OsimSystem(f)
    (act,) = s.actuators
    assert (act.coordinate, act.optimal_force, act.min_control, act.max_control) == (
        "lumbar_extension", 150.0, -math.inf, 0.5)
    x = s.state(_postures(s, 3, 1)[0])
    du = s.rhs(x, np.r_[np.full(18, 0.01), 1.0]) - s.rhs(x, np.r_[np.full(18, 0.01), 0.0])
    M = np.asarray(s.skeleton.coupled().crba(x[:s.nq]), float)
    e = np.zeros(s.nq)
    e[s.coordinate_names.index("lumbar_extension")] = 150.0
    np.testing.assert_allclose(du[s.nq:2 * s.nq], np.linalg.solve(M, e), rtol=1e-9)


def test_forces_it_does_not_model_are_named_not_dropped(tmp_path):
    from musclesim.errors import ModelFileError

    f = _with_forces(tmp_path, """
        <ExpressionBasedCoordinateForce name="knee_spring"><coordinate>knee_angle_r</coordinate>
        <expression>-10*q</expression></ExpressionBasedCoordinateForce>
        <PointActuator name="push"><body>pelvis</body></PointActuator>""")
    with pytest.raises(ModelFileError) as err:
        OsimSystem(f)
    text = str(err.value)
    assert "2 force(s)" in text and "knee_spring" in text and "push" in text
    assert text.index("knee_spring") < text.index("'push'")  # file order
    assert "SmoothSphereHalfSpaceForce" in text  # what is valid
