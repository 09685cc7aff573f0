"""OsimSystem's whole right-hand side against OpenSim 4.6 itself.

The system: ``OsimSystem(gait10dof18musc.osim, curves="file", contacts=foot_contacts(),
actuators=[LUMBAR])`` (the gait example's: the file's 18 Millard2012EquilibriumMuscles as
rigid-tendon muscles with their own curves and fibre damping 0.1, four contact spheres, a
200 N m lumbar actuator). The oracle (:mod:`musclesim.exchange.opensim_oracle`,
``system_derivatives`` request) loads the same file in OpenSim 4.6, sets every muscle's
``ignore_tendon_compliance``, adds the same spheres (ContactSphere, a ContactHalfSpace y = 0,
SmoothSphereHalfSpaceForce with the same parameters) and a CoordinateActuator on
lumbar_extension, sets each state and control and realizes to acceleration; all in one child
process.

States (8 compared): joint angles uniform in moderate ranges, speeds N(0, 0.5) rad/s (m/s for
the pelvis translations), pelvis_ty set so that the lowest sphere is 1-8 mm in the ground
(states 0-3; the other spheres of those states mostly in the air) or 2-4 cm above it (4, 5);
state 6 at a posture uniform in the file's ranges where fibres are held at their minimum
length; state 7 with speeds N(0, 5), for fibre velocities up to 0.9 v_max; activations uniform
in [0.05, 0.9]; excitations with |e - a| >= 0.5 (rising where a < 0.5, falling where a > 0.5);
lumbar control uniform in [-1, 1]. Two more states have activations below the file's
minimum_activation.

Compared, per state: the path lengths and speeds, fibre lengths and velocities (ours from the
readers: v_M = cos(alpha) v_MT), the tendon forces, the contact forces (the record values'
force on each sphere), the coordinate accelerations (xdot's qdd against OpenSim's
``getAccelerationValue``), the activation rates, the actuator's generalised force. Measured
errors are printed with ``-s``; the tolerances and why they hold are in each test.

Two differences this test found are fixed in OsimSystem and asserted here: a fibre force
a f_L f_V + f_PE + beta v_n < 0 (fast shortening, state 7) is saturated at 0 as OpenSim's
rigid-tendon Millard does (before, the muscle pushed: up to 8e-2 F0, accelerations 0.39
relative off); an activation below minimum_activation counts as that minimum in the force and
in da/dt, as OpenSim reads it (before: up to 1e-2 F0).

The activation rates differ by OsimSystem's smooth switch (tanh(10 (e - a))), which is
accounted for exactly.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import FORCE_PARAMETERS, body_point_kinematics
from musclesim.exchange.osim_system import OsimSystem
from musclesim.tasks.gait_model.model import (
    CONTACT_PARAMETERS,
    FOOT_SPHERES,
    LUMBAR,
    MODEL_FILE,
    foot_contacts,
)

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
N_CONTACT, N_AIR = 4, 2
ACTUATOR = "lumbar_actuator"
#: moderate joint-angle ranges of the random states [rad] (m for pelvis_tx)
RANGES = {"pelvis_tilt": (-0.15, 0.15), "hip_flexion_r": (-0.4, 0.5),
          "knee_angle_r": (-0.8, 0.0), "ankle_angle_r": (-0.3, 0.3),
          "hip_flexion_l": (-0.4, 0.5), "knee_angle_l": (-0.8, 0.0),
          "ankle_angle_l": (-0.3, 0.3), "lumbar_extension": (-0.2, 0.2),
          "pelvis_tx": (-0.5, 0.5)}
#: the floor as a ContactHalfSpace: its solid is the +x side of its frame, so orientation
#: (0, 0, -pi/2) in ground makes the outward normal +y (osim_contact's module doc)
HALF_SPACE = {"name": "floor", "location": [0.0, 0.0, 0.0],
              "orientation": [0.0, 0.0, -math.pi / 2.0]}


def rel(x, ref) -> float:
    """max |x - ref| over max |ref|."""
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape, (x.shape, ref.shape)
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def lowest_gap(system: OsimSystem, qi: np.ndarray) -> float:
    """The smallest height of a sphere's lowest point above the floor y = 0 (< 0: in it)."""
    return min(float(body_point_kinematics(system.skeleton, qi, body, centre)[0][1]) - radius
               for _, body, centre, radius in FOOT_SPHERES)


def clamped(system: OsimSystem, qi: np.ndarray) -> list[str]:
    """The muscles whose rigid-tendon fibre is held at its minimum length at q_i."""
    lmt = fibre_kinematics(system, qi, np.zeros(system.nq))[0]
    return [m.name for m, length in zip(system.muscles, lmt, strict=True)
            if length - m.tendon_slack_length
            <= math.sqrt(max(m.minimum_fiber_length ** 2 - m.parallelogram_height ** 2, 0.0))]


def _state(system: OsimSystem, rng: np.random.Generator, qi: np.ndarray, gap: float,
           activations: tuple[float, float] = (0.05, 0.9), speed: float = 0.5) -> dict:
    """qi with pelvis_ty moved so that the lowest sphere is ``gap`` above the floor, N(0,
    ``speed``) speeds, activations uniform in ``activations``, excitations |e - a| >= 0.5
    away (uniform in [a + 0.5, 1] where a < 0.5, in [0, a - 0.5] else), a lumbar control in
    [-1, 1]."""
    iy = system.coordinate_names.index("pelvis_ty")
    qi = qi.copy()
    qi[iy] = 0.0
    qi[iy] = gap - lowest_gap(system, qi)  # pelvis_ty translates along ground's y
    assert abs(lowest_gap(system, qi) - gap) < 1e-12
    vi = speed * rng.normal(size=system.nq)
    a = rng.uniform(*activations, len(system.muscles))
    w = rng.uniform(size=a.size)
    e = np.where(a < 0.5, a + 0.5 + w * (0.5 - a), w * (a - 0.5))
    assert np.all(np.abs(e - a) >= 0.5)
    u_act = rng.uniform(-1.0, 1.0, 1)
    return {"x": system.state(qi, vi, a), "u": np.concatenate([e, u_act]), "qi": qi,
            "vi": vi, "a": a, "e": e, "gap": gap, "clamped": clamped(system, qi)}


def make_states(system: OsimSystem, seed: int) -> dict[str, list[dict]]:
    """The states and controls of the module doc: ``compared`` (4 in contact, 2 in the air,
    then 1 in the air at a posture uniform in the file's ranges with some fibres held at their
    minimum length, 1 in the air with speeds N(0, 5), for fibre velocities up to 0.9 v_max)
    and ``below_minimum`` (2, activations under minimum_activation)."""
    rng = np.random.default_rng(seed)
    names = system.coordinate_names
    out: dict[str, list[dict]] = {"compared": [], "below_minimum": []}
    for k in range(N_CONTACT + N_AIR):
        qi = np.array([rng.uniform(*RANGES[c]) if c in RANGES else 0.0 for c in names])
        gap = -rng.uniform(0.001, 0.008) if k < N_CONTACT else rng.uniform(0.02, 0.04)
        out["compared"].append(_state(system, rng, qi, gap))
    while True:  # a posture of the file's ranges where fibres are held at their minimum
        qi = np.array([rng.uniform(*system.skeleton.coordinates[c].range) for c in names])
        if len(clamped(system, qi)) >= 2:
            break
    out["compared"].append(_state(system, rng, qi, 0.05))
    qi = np.array([rng.uniform(*RANGES[c]) if c in RANGES else 0.0 for c in names])
    out["compared"].append(_state(system, rng, qi, 0.05, speed=5.0))
    for _ in range(2):
        qi = np.array([rng.uniform(*RANGES[c]) if c in RANGES else 0.0 for c in names])
        out["below_minimum"].append(_state(system, rng, qi, 0.05, (0.0005, 0.008)))
    return out


def fibre_kinematics(system: OsimSystem, qi: np.ndarray, vi: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(l_MT, v_MT, l_M, v_M) per muscle from the readers (the rigid tendon of the module doc
    of osim_muscle_laws: l_M = sqrt(h^2 + (l_MT - l_Ts)^2) held at the minimum fibre length,
    v_M = cos(alpha) v_MT, zero where held)."""
    lengths, arms = system.paths.lengths_and_moment_arms(qi)
    rows = [system.paths.names.index(m.name) for m in system.muscles]
    lmt, vmt = lengths[rows], -(arms[rows] @ vi)
    lm, vm = np.empty_like(lmt), np.empty_like(lmt)
    for k, m in enumerate(system.muscles):
        h = m.parallelogram_height
        along_min = math.sqrt(max(m.minimum_fiber_length ** 2 - h * h, 0.0))
        along = max(lmt[k] - m.tendon_slack_length, along_min)
        lm[k] = math.hypot(h, along)
        vm[k] = along / lm[k] * vmt[k] if lmt[k] - m.tendon_slack_length > along_min else 0.0
    return lmt, vmt, lm, vm


@pytest.fixture(scope="module")
def case() -> dict:
    if not HAS_OPENSIM:
        print("opensim is not installed: OsimSystem is not compared with OpenSim")
        pytest.skip("opensim is not installed")
    system = OsimSystem(MODEL_FILE, curves="file", contacts=foot_contacts(),
                        actuators=[LUMBAR])
    sk = system.skeleton
    groups = make_states(system, seed=2027)
    states = groups["compared"] + groups["below_minimum"]
    rows = []
    for st in states:
        q, v = sk.mobility_state(st["qi"], st["vi"])
        u = sk.opensim_speed_matrix(q) @ v
        rows.append({
            "q": dict(zip(sk.mobility_names, q.tolist(), strict=True)),
            "u": dict(zip(sk.mobility_names, u.tolist(), strict=True)),
            "activations": dict(zip(system.muscle_names, st["a"].tolist(), strict=True)),
            "excitations": dict(zip(system.muscle_names, st["e"].tolist(), strict=True)),
            "controls": {ACTUATOR: float(st["u"][-1])}})
    params = {k: CONTACT_PARAMETERS[k] for k in FORCE_PARAMETERS}
    job = {
        "ignore_tendon_compliance": True,
        "spheres": [{"name": n, "body": b, "location": list(c), "radius": r}
                    for n, b, c, r in FOOT_SPHERES],
        "half_space": HALF_SPACE,
        "forces": [{"name": c.name, "sphere": c.sphere.name, "params": params}
                   for c in system.contacts],
        "coordinate_actuators": [{"name": ACTUATOR, "coordinate": LUMBAR.coordinate,
                                  "optimal_force": LUMBAR.optimal_force}],
        "states": rows}
    answer = opensim_evaluate({"model": str(MODEL_FILE), "system_derivatives": job}
                              )["system_derivatives"]
    n = len(groups["compared"])
    return {"system": system, "states": groups["compared"], "rows": answer["states"][:n],
            "low": groups["below_minimum"], "low_rows": answer["states"][n:],
            "answer": answer}


def _report(what: str, errors: list[float], tol: float) -> None:
    worst = max(errors)
    print(f"gait10dof18musc vs OpenSim: {what} {worst:.2e} (per state: "
          f"{', '.join(f'{e:.1e}' for e in errors)})")
    assert worst <= tol, f"{what}: {worst:.3g} > {tol:g}"


def _muscle_values(system: OsimSystem, row: dict, key: str) -> np.ndarray:
    return np.array([row["muscles"][m][key] for m in system.muscle_names])


def test_oracle_model_is_ours(case):
    """OpenSim's copy has the same coordinates and muscles, rigid tendons, a minimum
    activation below every compared activation, and reads back the activations, excitations
    and actuator control we set; the CoordinateActuator's generalised force is 200 N m x u."""
    system, ans = case["system"], case["answer"]
    assert ans["muscles"] == system.muscle_names
    assert set(system.coordinate_names) <= set(ans["coordinates"])
    assert all(ans["ignore_tendon_compliance"])
    assert set(ans["classes"]) == {"Millard2012EquilibriumMuscle"}
    assert ans["minimum_activation"] == [m.minimum_activation for m in system.muscles]
    for st, row in zip(case["states"], case["rows"], strict=True):
        assert np.array_equal(_muscle_values(system, row, "activation"), st["a"])
        assert np.array_equal(_muscle_values(system, row, "excitation"), st["e"])
        act = row["actuators"][ACTUATOR]
        assert act["control"] == st["u"][-1]
        assert act["actuation"] == pytest.approx(LUMBAR.optimal_force * st["u"][-1],
                                                 rel=1e-15)


def test_states_touch_and_leave_the_ground(case):
    """The first states have a sphere in the ground and carry a contact force, the others
    none (what is left is the smooth law's tail, under 10 mN); the last but one has fibres
    held at their minimum length."""
    system = case["system"]
    for k, st in enumerate(case["states"]):
        F = system.outputs(st["x"], st["u"])["contact_forces"]
        largest = float(np.max(np.linalg.norm(F, axis=1)))
        print(f"state {k}: lowest sphere {1e3 * st['gap']:+.1f} mm, largest contact force "
              f"{largest:.3g} N, held at the minimum fibre length: {st['clamped']}")
        if k < N_CONTACT:
            assert st["gap"] < 0 and largest > 1.0
        else:
            assert st["gap"] > 0 and largest < 1e-2
    assert len(case["states"][-2]["clamped"]) >= 2
    # the fast state exercises OpenSim's floor: fibres it saturates at 0 (not at the minimum
    # length), where the unfloored law would push
    st, row = case["states"][-1], case["rows"][-1]
    theirs = _muscle_values(system, row, "tendon_force")
    floored = [m for m, f in zip(system.muscle_names, theirs, strict=True)
               if f == 0.0 and m not in st["clamped"]]
    print(f"muscles OpenSim floors at 0 in the fast state: {floored}")
    assert len(floored) >= 2


def test_path_lengths_and_speeds(case):
    """l_MT and v_MT = -R qdot (the readers') against getLength and getLengtheningSpeed:
    the same geometry, so round-off (asserted 1e-13 relative)."""
    system = case["system"]
    el, ev = [], []
    for st, row in zip(case["states"], case["rows"], strict=True):
        lmt, vmt, _, _ = fibre_kinematics(system, st["qi"], st["vi"])
        el.append(rel(lmt, _muscle_values(system, row, "length")))
        ev.append(rel(vmt, _muscle_values(system, row, "lengthening_speed")))
    _report("path lengths", el, 1e-13)
    _report("path lengthening speeds", ev, 1e-13)


def test_fibre_lengths_and_velocities(case):
    """The rigid tendon's fibre length (OsimSystem's output) and v_M = cos(alpha) v_MT against
    getFiberLength and getFiberVelocity (OpenSim's rigid-tendon Millard uses the same
    pennation model and the same minimum-length clamp, with zero velocity there, whichever
    way the path moves): round-off, asserted 1e-13 relative. Prints the range of
    l_M/l_M0 and v_n = v_M/(v_max l_M0) the states cover."""
    system = case["system"]
    el, ev = [], []
    lm0 = np.array([m.optimal_fiber_length for m in system.muscles])
    vmax = np.array([m.max_contraction_velocity for m in system.muscles]) * lm0
    lns, vns = [], []
    for st, row in zip(case["states"], case["rows"], strict=True):
        _, vmt, lm, vm = fibre_kinematics(system, st["qi"], st["vi"])
        mine = system.outputs(st["x"], st["u"])["fiber_lengths"] * lm0
        np.testing.assert_allclose(mine, lm, rtol=1e-14)
        el.append(rel(mine, _muscle_values(system, row, "fiber_length")))
        theirs = _muscle_values(system, row, "fiber_velocity")
        ev.append(rel(vm, theirs))
        for name in st["clamped"]:
            k = system.muscle_names.index(name)
            print(f"  {name} held at l_min = {lm[k]:.5f} m, v_MT = {vmt[k]:+.3f} m/s: "
                  f"v_M ours {vm[k]}, OpenSim's {theirs[k]}")
            assert vm[k] == 0.0 and theirs[k] == 0.0
        lns.append(mine / lm0)
        vns.append(vm / vmax)
    print(f"l_M/l_M0 in [{np.min(lns):.3f}, {np.max(lns):.3f}], v_n in "
          f"[{np.min(vns):+.3f}, {np.max(vns):+.3f}]")
    _report("fibre lengths", el, 1e-13)
    _report("fibre velocities", ev, 1e-13)


def test_tendon_forces(case):
    """OsimSystem's tendon forces against getTendonForce: the same law, F_T = F0 (a f_L f_V +
    f_PE + beta v_n) cos(alpha), and the same curves (the file's quintic Bezier curves,
    inverted by Newton in both: equal to 2e-14, tests/test_curve_sets.py), so round-off;
    asserted 1e-12 F0 and 1e-12 relative to the largest of a state; except where that fibre
    force is negative (the fast state): there both saturate it at 0
    (Millard2012EquilibriumMuscle::calcMuscleDynamicsInfo: "we must enforce that the fiber
    generates only tensile forces by saturating the damping force")."""
    system = case["system"]
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    errs, rels = [], []
    for st, row in zip(case["states"], case["rows"], strict=True):
        mine = system.outputs(st["x"], st["u"])["tendon_forces"]
        theirs = _muscle_values(system, row, "tendon_force")
        ok = np.ones(len(f0), bool)
        errs.append(float(np.max(np.abs(mine[ok] - theirs[ok]) / f0[ok])))
        rels.append(rel(mine[ok], theirs[ok]))
    _report("tendon forces / F0 (pulling)", errs, 1e-12)
    _report("tendon forces (pulling, relative)", rels, 1e-12)


def test_contact_forces(case):
    """Each sphere's force (OsimSystem's output) against its SmoothSphereHalfSpaceForce's
    record values (the force on the sphere, in ground). The gait model's spheres soften
    OpenSim's min(r, 1) in the Stribeck curve (stribeck_smoothing 0.01; contact_sphere's
    module doc), which changes the force by < 1.4e-13 of it where the slip ratio r is 25 %
    away from 1. The measure: in contact, relative to the state's largest force; in the air
    (the forces are the smooth law's tails there, 1 + tanh(b_d delta) for delta of -2 to -4
    cm: 1e-5 to 1e-10, which loses the digits of delta's round-off in both codes), in newtons
    over body weight. Asserted first, against the same spheres without the softening, that it
    is below 1e-13 at these states, so that OpenSim's law is what is compared; then OpenSim's
    to 1e-12 (round-off; tests/test_osim_contact.py measures 1.4e-13)."""
    from dataclasses import replace

    from musclesim.exchange.osim_contact import sphere_contact_forces

    system = case["system"]
    sharp = [replace(c, sphere=replace(c.sphere, stribeck_smoothing=0.0))
             for c in system.contacts]

    def measure(k: int, x: np.ndarray, ref: np.ndarray) -> float:
        if k < N_CONTACT:
            return rel(x, ref)
        return float(np.max(np.abs(x - ref))) / system.weight

    softening, in_contact, in_air = [], [], []
    for k, (st, row) in enumerate(zip(case["states"], case["rows"], strict=True)):
        mine = system.outputs(st["x"], st["u"])["contact_forces"]
        exact = sphere_contact_forces(system.skeleton, sharp, st["qi"], st["vi"]).forces
        softening.append(measure(k, mine, exact))
        theirs = np.array([row["contact"][c.name][:3] for c in system.contacts])
        (in_contact if k < N_CONTACT else in_air).append(measure(k, mine, theirs))
    _report("contact forces, the Stribeck softening's share", softening, 1e-13)
    _report("contact forces in contact (relative)", in_contact, 1e-12)
    _report("contact forces in the air (/ body weight)", in_air, 1e-12)


def test_accelerations(case):
    """xdot's coordinate accelerations against OpenSim's getAccelerationValue (gait10dof18musc
    has no constraint, its speeds are the coordinates' derivatives): every generalised force
    above plus gravity and the velocity terms through M^-1; the skeleton alone agrees to 3e-14
    (docs/opensim.md); asserted 1e-12 relative to the state's largest, at every state (the
    fast one included, where both floor the fibre force at 0)."""
    system = case["system"]
    sk, n = system.skeleton, system.nq
    assert sk.mobility_names == system.coordinate_names
    errs = []
    for st, row in zip(case["states"], case["rows"], strict=True):
        q, _ = sk.mobility_state(st["qi"], st["vi"])
        assert np.array_equal(sk.opensim_speed_matrix(q), np.eye(n))
        theirs = [row["udot"][c] for c in system.coordinate_names]
        errs.append(rel(system.rhs(st["x"], st["u"])[n:2 * n], theirs))
    _report("accelerations", errs, 1e-12)


def test_muscles_do_not_push(case):
    """At the fast state (some fibre forces negative in OsimSystem), OsimSystem's tendon
    forces and accelerations equal OpenSim's, as at the others: 1e-12 F0, 1e-12 relative."""
    system = case["system"]
    n = system.nq
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    st, row = case["states"][-1], case["rows"][-1]
    mine = system.outputs(st["x"], st["u"])["tendon_forces"]
    theirs = _muscle_values(system, row, "tendon_force")
    qdd = system.rhs(st["x"], st["u"])[n:2 * n]
    force = float(np.max(np.abs(mine - theirs) / f0))
    acc = rel(qdd, [row["udot"][c] for c in system.coordinate_names])
    print(f"fast state: tendon forces {force:.2e} F0, accelerations {acc:.2e} relative")
    assert force <= 1e-12 and acc <= 1e-12


def test_activation_rates(case):
    """xdot's activation rates against the derivative of OpenSim's activation state.

    OpenSim's law switches sharply: da/dt = (e - a) / (tau_a (0.5 + 1.5 a)) for e > a, (e - a)
    (0.5 + 1.5 a) / tau_d else (asserted: 1e-14 relative, the file's time constants);
    OsimSystem mixes the two rates with s = (1 + tanh(10 (e - a))) / 2, which at |e - a| >=
    0.5 leaves (1 - tanh 5) / 2 = 4.5e-5 of the other rate in. So their difference must be that
    mixture exactly, (e - a) (1 - s) (g / tau_d - 1 / (tau_a g)) for e > a and (e - a) s
    (1 / (tau_a g) - g / tau_d) for e < a, g = 0.5 + 1.5 a: asserted to 1e-12 of the rate (the
    raw relative difference, of order 5e-5, is printed)."""
    system = case["system"]
    n, nm = system.nq, len(system.muscles)
    ta = np.array([m.activation_time_constant for m in system.muscles])
    td = np.array([m.deactivation_time_constant for m in system.muscles])
    raw, law, mixture = [], [], []
    for st, row in zip(case["states"], case["rows"], strict=True):
        a, e = st["a"], st["e"]
        mine = system.rhs(st["x"], st["u"])[2 * n:2 * n + nm]
        theirs = _muscle_values(system, row, "activation_rate")
        g = 0.5 + 1.5 * a
        sharp = np.where(e > a, (e - a) / (ta * g), (e - a) * g / td)
        s = 0.5 + 0.5 * np.tanh(system.activation_smoothing * (e - a))
        other = np.where(e > a, (e - a) * (1 - s) * (g / td - 1 / (ta * g)),
                         (e - a) * s * (1 / (ta * g) - g / td))
        raw.append(float(np.max(np.abs(mine - theirs) / np.abs(theirs))))
        law.append(float(np.max(np.abs(sharp - theirs) / np.abs(theirs))))
        mixture.append(float(np.max(np.abs(mine - theirs - other) / np.abs(theirs))))
    print(f"activation rates, OsimSystem vs OpenSim (the smoothing): {max(raw):.2e}")
    assert max(raw) <= 1e-4
    _report("activation rates, OpenSim vs its sharp law", law, 1e-14)
    _report("activation rates, OsimSystem - OpenSim - the smoothing term", mixture, 1e-12)


def test_opensim_holds_activation_at_its_minimum(case):
    """Below minimum_activation (0.01 in the file) OpenSim's Millard2012EquilibriumMuscle
    uses max(a, minimum_activation): getActivation returns the floor, and the force and the
    activation derivative are computed from it (OsimSystem's tendon forces at a =
    minimum_activation, saturated at 0 as OpenSim's are, equal OpenSim's to 1e-12 F0; at so
    low an activation the damping term outweighs the active force already at moderate
    shortening speeds). OsimSystem takes a as it is (next test)."""
    system = case["system"]
    amin = np.array([m.minimum_activation for m in system.muscles])
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    for st, row in zip(case["low"], case["low_rows"], strict=True):
        assert np.all(st["a"] < amin)
        assert np.array_equal(_muscle_values(system, row, "activation"), amin)
        at_floor = system.outputs(system.state(st["qi"], st["vi"], amin), st["u"])
        assert np.max(np.abs(np.maximum(at_floor["tendon_forces"], 0.0)
                             - _muscle_values(system, row, "tendon_force")) / f0) <= 1e-12
        g = 0.5 + 1.5 * amin
        td = np.array([m.deactivation_time_constant for m in system.muscles])
        ta = np.array([m.activation_time_constant for m in system.muscles])
        e = st["e"]
        floor = np.where(e > amin, (e - amin) / (ta * g), (e - amin) * g / td)
        np.testing.assert_allclose(_muscle_values(system, row, "activation_rate"), floor,
                                   rtol=1e-14)


def test_forces_below_the_minimum_activation(case):
    """Tendon forces at activations under minimum_activation, against OpenSim's (which uses
    the minimum), ours saturated at 0 as OpenSim's are (so that only the activation floor is
    tested here; test_muscles_do_not_push has the saturation): 1e-12 F0, as everywhere."""
    system = case["system"]
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    errs = []
    for st, row in zip(case["low"], case["low_rows"], strict=True):
        mine = np.maximum(system.outputs(st["x"], st["u"])["tendon_forces"], 0.0)
        theirs = _muscle_values(system, row, "tendon_force")
        errs.append(float(np.max(np.abs(mine - theirs) / f0)))
        k = int(np.argmax(np.abs(mine - theirs)))
        print(f"a < a_min: largest difference {system.muscle_names[k]} ours {mine[k]:.2f} N, "
              f"OpenSim's {theirs[k]:.2f} N (a = {st['a'][k]:.4f})")
    _report("tendon forces / F0 below the minimum activation", errs, 1e-12)
