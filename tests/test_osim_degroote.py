"""DeGrooteFregly2016Muscle read from a file (osim_muscles) and modelled by OsimSystem
(``curves="file"``), against OpenSim 4.6 itself.

The model: gait10dof18musc's 18 Millard muscles replaced in OpenSim by DeGrooteFregly2016Muscles
(``DeGrooteFregly2016Muscle::replaceMuscles``, what Moco's
``ModOpReplaceMusclesWithDeGrooteFregly2016`` does; it copies the Millard time constants,
damping 0.1, passive strain 0.7 and tendon strain 0.049), then non-default properties set
(:data:`PROPERTIES`: time constants, activation smoothing, damping, tendon and passive strains,
active-force width, one muscle without passive force) and the model printed by OpenSim to a
temporary .osim, which musclesim reads. Every muscle gets the same time constants and smoothing:
OpenSim 4.6 keeps those of the first DeGrooteFregly2016Muscle it evaluates for all of them
(osim_muscles' module doc).

Compared (opensim_oracle's ``degroote_system`` request; measured errors printed with ``-s``):
the properties read; the curves; with rigid tendons at 6 states (3 with a foot sphere in the
ground, 1 in the air, 1 fast, 1 at a posture of the file's full ranges, where some paths are
shorter than their tendons) fibre lengths and velocities, tendon forces, activation rates
and accelerations; with compliant tendons (OpenSim's explicit mode, its state the normalised
tendon force, ours the fibre length) at 3 states the same plus the tendon-force rates; the
static equilibrium (fibre lengths and tendon forces) at 3 postures x 2 activations. Then wrong
or unsupported property values raise ModelFileError naming the property and its line.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import FORCE_PARAMETERS, body_point_kinematics
from musclesim.exchange.osim_muscles import read_osim_muscles
from musclesim.exchange.osim_system import OsimSystem
from musclesim.tasks.gait_model.model import (
    CONTACT_PARAMETERS,
    FOOT_SPHERES,
    LUMBAR,
    MODEL_FILE,
    foot_contacts,
)

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
ACTUATOR = "lumbar_actuator"
HALF_SPACE = {"name": "floor", "location": [0.0, 0.0, 0.0],
              "orientation": [0.0, 0.0, -math.pi / 2.0]}
#: the non-default properties given in OpenSim ("*": every muscle)
PROPERTIES = {
    "*": {"activation_time_constant": 0.012, "deactivation_time_constant": 0.05,
          "activation_dynamics_smoothing": 3.0, "fiber_damping": 0.05,
          "tendon_strain_at_one_norm_force": 0.06, "active_force_width_scale": 1.3,
          "passive_fiber_strain_at_one_norm_force": 0.55},
    "soleus_r": {"ignore_passive_fiber_force": True},
    "vasti_l": {"tendon_strain_at_one_norm_force": 0.04, "active_force_width_scale": 1.0},
}
RANGES = {"pelvis_tilt": (-0.15, 0.15), "hip_flexion_r": (-0.4, 0.5),
          "knee_angle_r": (-0.8, 0.0), "ankle_angle_r": (-0.3, 0.3),
          "hip_flexion_l": (-0.4, 0.5), "knee_angle_l": (-0.8, 0.0),
          "ankle_angle_l": (-0.3, 0.3), "lumbar_extension": (-0.2, 0.2),
          "pelvis_tx": (-0.5, 0.5)}
#: the fast state's speed scale [rad/s, m/s]: fibres shortening faster than v_max, where
#: f_V < 0 and OpenSim's DeGrooteFregly2016Muscle pushes
FAST = 30.0
L_PTS = np.linspace(0.1, 1.9, 37)
LT_PTS = np.linspace(0.98, 1.07, 19)
F_PTS = np.linspace(0.0, 2.0, 21)


def rel(x, ref) -> float:
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    assert x.shape == ref.shape
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def _report(what: str, errors: list[float], tol: float) -> None:
    worst = max(errors)
    print(f"DeGroote gait10dof18musc vs OpenSim: {what} {worst:.2e} (per state: "
          f"{', '.join(f'{e:.1e}' for e in errors)})")
    assert worst <= tol, f"{what}: {worst:.3g} > {tol:g}"


def _lowest_gap(system: OsimSystem, q: np.ndarray) -> float:
    return min(float(body_point_kinematics(system.skeleton, q, body, centre)[0][1]) - radius
               for _, body, centre, radius in FOOT_SPHERES)


def _postures(system: OsimSystem, rng) -> list[dict]:
    """q, qdot, a, e, lumbar control of the module doc's 6 states."""
    names = system.coordinate_names
    iy = names.index("pelvis_ty")
    out = []
    for k in range(6):
        if k == 5:
            q = np.array([rng.uniform(*system.skeleton.coordinates[c].range) for c in names])
        else:
            q = np.array([rng.uniform(*RANGES[c]) if c in RANGES else 0.0 for c in names])
        gap = -rng.uniform(0.001, 0.008) if k < 3 else rng.uniform(0.02, 0.05)
        q[iy] = 0.0
        q[iy] = gap - _lowest_gap(system, q)
        v = (FAST if k == 4 else 0.5) * rng.normal(size=q.size)
        a = rng.uniform(0.05, 0.9, 18)
        out.append({"q": q, "v": v, "a": a, "e": rng.uniform(0.0, 1.0, 18),
                    "u_act": float(rng.uniform(-1.0, 1.0))})
    return out


def _row(system: OsimSystem, st: dict) -> dict:
    sk = system.skeleton
    q, v = sk.mobility_state(st["q"], st["v"])
    u = sk.opensim_speed_matrix(q) @ v
    return {"q": dict(zip(sk.mobility_names, q.tolist(), strict=True)),
            "u": dict(zip(sk.mobility_names, u.tolist(), strict=True)),
            "activations": dict(zip(system.muscle_names, st["a"].tolist(), strict=True)),
            "excitations": dict(zip(system.muscle_names, st["e"].tolist(), strict=True)),
            "controls": {ACTUATOR: st["u_act"]}}


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> dict:
    if not HAS_OPENSIM:
        pytest.skip("opensim is not installed")
    file = tmp_path_factory.mktemp("degroote") / "gait10dof18musc_degroote.osim"
    rng = np.random.default_rng(2031)
    eq_postures = [{c: float(rng.uniform(*RANGES[c])) if c in RANGES else 0.0
                    for c in RANGES} for _ in range(3)]
    eq_activations = [0.05, 0.6]
    first = opensim_evaluate({"model": str(MODEL_FILE), "degroote_system": {
        "save": str(file), "properties": PROPERTIES,
        "curves": {"lengths": L_PTS.tolist(), "tendon_lengths": LT_PTS.tolist(),
                   "tendon_forces": F_PTS.tolist()},
        "equilibrium": {"states": eq_postures, "activations": eq_activations}}}
    )["degroote_system"]
    rigid = OsimSystem(file, curves="file", contacts=foot_contacts(), actuators=[LUMBAR])
    compliant = OsimSystem(file, curves="file", tendon="compliant", contacts=foot_contacts(),
                           actuators=[LUMBAR])
    states = _postures(rigid, rng)
    c_states = []
    for st in states[:3]:  # compliant: tendon forces 0.9-1.1 x the static equilibrium's
        lmt = compliant.paths.lengths(st["q"])[compliant._path_rows]
        ft, lm = [], []
        for k, m in enumerate(compliant.muscles):
            eq = m.variant(ignore_tendon_compliance=False).equilibrium(lmt[k], st["a"][k])
            f = float(eq.normalized_tendon_force) * rng.uniform(0.9, 1.1)
            c = m.curves
            lt = m.tendon_slack_length * float(c.tendon_force_length_inverse(f))
            assert lmt[k] - lt > 0.0
            ft.append(f)
            lm.append(math.hypot(lmt[k] - lt, m.parallelogram_height) / m.optimal_fiber_length)
        c_states.append({**st, "ft": np.array(ft), "lm": np.array(lm)})
    params = {k: CONTACT_PARAMETERS[k] for k in FORCE_PARAMETERS}
    extras = {"spheres": [{"name": n, "body": b, "location": list(c), "radius": r}
                          for n, b, c, r in FOOT_SPHERES],
              "half_space": HALF_SPACE,
              "forces": [{"name": c.name, "sphere": c.sphere.name, "params": params}
                         for c in rigid.contacts],
              "coordinate_actuators": [{"name": ACTUATOR, "coordinate": LUMBAR.coordinate,
                                        "optimal_force": LUMBAR.optimal_force}]}
    rigid_rows = [_row(rigid, st) for st in states]
    comp_rows = [{**_row(compliant, st), "normalized_tendon_forces": dict(
        zip(compliant.muscle_names, st["ft"].tolist(), strict=True))} for st in c_states]
    second = opensim_evaluate({"model": str(file), "degroote_system": {
        "replace": False,
        "variants": [{"ignore_tendon_compliance": True, **extras, "states": rigid_rows},
                     {"ignore_tendon_compliance": False, **extras, "states": comp_rows}]}}
    )["degroote_system"]
    return {"file": file, "first": first, "rigid": rigid, "compliant": compliant,
            "states": states, "c_states": c_states, "eq_postures": eq_postures,
            "eq_activations": eq_activations, "rigid_rows": second["variants"][0]["states"],
            "comp_rows": second["variants"][1]["states"], "second": second}


def _values(system: OsimSystem, row: dict, key: str) -> np.ndarray:
    return np.array([row["muscles"][m][key] for m in system.muscle_names])


def test_properties_read_as_opensim_has_them(case):
    """Every property musclesim reads equals the value OpenSim holds (OpenSim's defaults
    where the printed file leaves one out), and the curves are OpenSim's at every point."""
    read = read_osim_muscles(case["file"])
    assert read.notes == []
    props, curves = case["first"]["properties"], case["first"]["curves"]
    assert list(props) == read.names
    worst = 0.0
    for m in read.muscles:
        p = props[m.name]
        assert m.kind == "DeGrooteFregly2016Muscle"
        for name in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                     "pennation_angle_at_optimal", "max_contraction_velocity",
                     "activation_time_constant", "deactivation_time_constant",
                     "fiber_damping", "activation_dynamics_smoothing", "default_activation",
                     "default_normalized_tendon_force"):
            assert getattr(m, name) == p[name], name
        assert m.ignore_tendon_compliance == p["ignore_tendon_compliance"]
        assert m.tendon_compliance_dynamics_mode == p["tendon_compliance_dynamics_mode"]
        c = m.curves
        for name in ("tendon_strain_at_one_norm_force",
                     "passive_fiber_strain_at_one_norm_force", "active_force_width_scale"):
            assert getattr(c, name) == p[name], name
        assert c.ignore_passive_fiber_force == p["ignore_passive_fiber_force"]
        o = curves[m.name]
        worst = max(worst, rel(c.active_force_length(L_PTS), o["active"]),
                    rel(c.tendon_force_length(LT_PTS), o["tendon"]),
                    rel(c.tendon_force_length_inverse(F_PTS), o["tendon_inverse"]))
        if c.ignore_passive_fiber_force:
            assert o["passive"] == [0.0] * L_PTS.size
        else:
            worst = max(worst, rel(c.passive_force_length(L_PTS), o["passive"]))
    print(f"DeGroote curves vs OpenSim: {worst:.2e} relative")
    assert worst < 1e-13
    assert read.muscle("soleus_r").curves.ignore_passive_fiber_force
    assert read.muscle("vasti_l").curves.tendon_strain_at_one_norm_force == 0.04


def test_rigid_tendon_fibres_forces_accelerations(case):
    """Rigid tendons: l_M = sqrt(h^2 + (l_MT - l_Ts)^2) unclamped, v_M = cos(alpha) v_MT, F_T =
    F0 (a f_L f_V + f_PE + beta v_n) cos(alpha) unfloored, and the accelerations, against
    getFiberLength, getFiberVelocity, getTendonForce and getAccelerationValue."""
    system = case["rigid"]
    n = system.nq
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    lm0 = np.array([m.optimal_fiber_length for m in system.muscles])
    vmax = np.array([m.max_contraction_velocity for m in system.muscles]) * lm0
    lts = np.array([m.tendon_slack_length for m in system.muscles])
    el, ev, ef, ea = [], [], [], []
    negative, slack = 0, np.inf
    for st, row in zip(case["states"], case["rigid_rows"], strict=True):
        x = system.state(st["q"], st["v"], st["a"])
        u = np.r_[st["e"], st["u_act"]]
        o = system.outputs(x, u)
        xdot = system.rhs(x, u)
        el.append(rel(o["fiber_lengths"] * lm0, _values(system, row, "fiber_length")))
        theirs_v = _values(system, row, "fiber_velocity")
        mine_v = _rigid_fibre_velocities(system, st) * vmax
        ev.append(rel(mine_v, theirs_v))
        theirs_f = _values(system, row, "tendon_force")
        ef.append(float(np.max(np.abs(o["tendon_forces"] - theirs_f) / f0)))
        negative += int(np.sum(theirs_f < 0.0))
        assert np.array_equal(theirs_f < 0.0, o["tendon_forces"] < 0.0)
        slack = min(slack, float(np.min(_values(system, row, "length") - lts)))
        ea.append(rel(xdot[n:2 * n], [row["udot"][c] for c in system.coordinate_names]))
    print(f"rigid: {negative} negative tendon forces (ours where OpenSim's are); the smallest "
          f"l_MT - l_Ts {slack:.4f} m")
    assert negative >= 1
    _report("rigid fibre lengths", el, 1e-13)
    _report("rigid fibre velocities", ev, 1e-13)
    _report("rigid tendon forces / F0", ef, 1e-12)
    _report("rigid accelerations", ea, 1e-12)


def _rigid_fibre_velocities(system: OsimSystem, st: dict) -> np.ndarray:
    """v_n = cos(alpha) v_MT / v_max from the readers (OsimSystem's rigid-tendon rule)."""
    lengths, arms = system.paths.lengths_and_moment_arms(st["q"])
    rows = system._path_rows
    lmt, vmt = lengths[rows], -(arms[rows] @ st["v"])
    out = []
    for k, m in enumerate(system.muscles):
        along = lmt[k] - m.tendon_slack_length
        cos_a = along / math.hypot(along, m.parallelogram_height)
        out.append(cos_a * vmt[k] / (m.max_contraction_velocity * m.optimal_fiber_length))
    return np.array(out)


def test_activation_rates_are_opensims_law(case):
    """OpenSim's smooth law with the file's b = activation_dynamics_smoothing (3 here, not
    OsimSystem's 10), the file's time constants, a not clamped: 1e-13 relative."""
    system = case["rigid"]
    n, nm = system.nq, len(system.muscles)
    assert {m.activation_dynamics_smoothing for m in system.muscles} == {3.0}
    errs = []
    for st, row in zip(case["states"], case["rigid_rows"], strict=True):
        x = system.state(st["q"], st["v"], st["a"])
        mine = system.rhs(x, np.r_[st["e"], st["u_act"]])[2 * n:2 * n + nm]
        errs.append(rel(mine, _values(system, row, "activation_rate")))
        assert np.array_equal(_values(system, row, "excitation"), st["e"])
    _report("activation rates", errs, 1e-13)


def test_compliant_tendon(case):
    """Compliant tendons (explicit mode): our fibre-length state mapped from OpenSim's
    normalised tendon force; getFiberLength, getTendonForce (F0 f_T), getFiberVelocity (the
    closed-form f_V inverse, the damping not in it), the tendon-force rate f_T'(l_T) v_T /
    l_Ts from our fibre rate, and the accelerations."""
    system = case["compliant"]
    n, nm = system.nq, len(system.muscles)
    f0 = np.array([m.max_isometric_force for m in system.muscles])
    lm0 = np.array([m.optimal_fiber_length for m in system.muscles])
    lts = np.array([m.tendon_slack_length for m in system.muscles])
    el, ef, ev, er, ea, ed = [], [], [], [], [], []
    for st, row in zip(case["c_states"], case["comp_rows"], strict=True):
        x = system.state(st["q"], st["v"], st["a"], st["lm"])
        u = np.r_[st["e"], st["u_act"]]
        xdot = system.rhs(x, u)
        o = system.outputs(x, u)
        el.append(rel(st["lm"] * lm0, _values(system, row, "fiber_length")))
        ef.append(float(np.max(np.abs(o["tendon_forces"] - _values(system, row,
                                                                     "tendon_force")) / f0)))
        vm = xdot[2 * n + nm:] * lm0
        ev.append(rel(vm, _values(system, row, "fiber_velocity")))
        lengths, arms = system.paths.lengths_and_moment_arms(st["q"])
        lmt = lengths[system._path_rows]
        vmt = -(arms[system._path_rows] @ st["v"])
        rate = []
        for k, m in enumerate(system.muscles):
            lm = st["lm"][k] * lm0[k]
            cos_a = math.sqrt(1.0 - (m.parallelogram_height / lm) ** 2)
            c = m.curves
            lt = (lmt[k] - lm * cos_a) / lts[k]
            slope = c.TENDON_C1 * c.tendon_stiffness * math.exp(c.tendon_stiffness * (lt - 1))
            rate.append(slope * (vmt[k] - vm[k] / cos_a) / lts[k])
        er.append(rel(rate, _values(system, row, "normalized_tendon_force_rate")))
        ea.append(rel(xdot[n:2 * n], [row["udot"][c] for c in system.coordinate_names]))
        damping = _values(system, row, "damping_force")
        gap = _values(system, row, "fiber_force_along_tendon") - _values(system, row,
                                                                         "tendon_force")
        cos_all = np.cos(_values(system, row, "pennation_angle"))
        ed.append(float(np.max(np.abs(gap - damping * cos_all) / f0)))
    _report("compliant fibre lengths", el, 1e-13)
    _report("compliant tendon forces / F0", ef, 1e-13)
    _report("compliant fibre velocities", ev, 1e-11)
    _report("compliant tendon-force rates", er, 1e-11)
    _report("compliant accelerations", ea, 1e-12)
    _report("OpenSim's fibre force along the tendon - its tendon force - damping / F0", ed,
            1e-13)


def test_static_equilibrium(case):
    """OsimMuscle.equilibrium (compliant; the bisection on the tendon force in [0, 5] F0
    to the last bit) and OsimSystem.fiber_equilibrium against OpenSim's
    computeInitialFiberEquilibrium (bisection to 1e-10 F0): fibre lengths relative, tendon
    forces in F0."""
    system = case["compliant"]
    read = read_osim_muscles(case["file"])
    names = system.coordinate_names
    rows = iter(case["first"]["equilibrium"])
    el, ef, es = [], [], []
    for post in case["eq_postures"]:
        q = np.array([post.get(c, 0.0) for c in names])
        lmt = system.paths.lengths(q)[system._path_rows]
        for a in case["eq_activations"]:
            row = next(rows)
            assert row["activation"] == a
            mine_l, theirs_l, mine_f, theirs_f = [], [], [], []
            for k, m in enumerate(read.muscles):
                o = row["muscles"][m.name]
                assert "error" not in o, o
                assert o["length"] == pytest.approx(lmt[k], rel=1e-13)
                eq = m.variant(ignore_tendon_compliance=False).equilibrium(lmt[k], a)
                mine_l.append(float(eq.fiber_length))
                theirs_l.append(o["fiber_length"])
                mine_f.append(float(eq.normalized_tendon_force))
                theirs_f.append(o["normalized_tendon_force"])
            el.append(rel(mine_l, theirs_l))
            ef.append(float(np.max(np.abs(np.subtract(mine_f, theirs_f)))))
            lm0 = np.array([m.optimal_fiber_length for m in system.muscles])
            es.append(rel(system.fiber_equilibrium(q, np.full(18, a)) * lm0, theirs_l))
    _report("equilibrium fibre lengths", el, 1e-10)
    _report("equilibrium tendon forces / F0", ef, 2e-10)
    _report("OsimSystem.fiber_equilibrium fibre lengths", es, 1e-10)


BAD = [
    ("<tendon_compliance_dynamics_mode>implicit</tendon_compliance_dynamics_mode>",
     "tendon_compliance_dynamics_mode", "'explicit'"),
    ("<tendon_compliance_dynamics_mode>bogus</tendon_compliance_dynamics_mode>",
     "tendon_compliance_dynamics_mode", "explicit, implicit"),
    ("<active_force_width_scale>0.5</active_force_width_scale>", "active_force_width_scale",
     ">= 1"),
    ("<optimal_force>1</optimal_force>", "optimal_force", "max_isometric_force"),
    ("<ignore_activation_dynamics>true</ignore_activation_dynamics>",
     "ignore_activation_dynamics", "false"),
    ("<activation_dynamics_smoothing>0</activation_dynamics_smoothing>",
     "activation_dynamics_smoothing", "> 0"),
    ("<default_normalized_tendon_force>6</default_normalized_tendon_force>",
     "default_normalized_tendon_force", "[0, 5]"),
    ("<minimum_activation>0.01</minimum_activation>", "minimum_activation",
     "activation_dynamics_smoothing"),
]


@pytest.mark.parametrize(("element", "name", "valid"), BAD)
def test_bad_property_values_raise(case, tmp_path, element, name, valid):
    """A wrong or unsupported value (or a Millard property) in the second muscle raises
    ModelFileError naming the property, the muscle, the line and what is valid."""
    text = case["file"].read_text()
    anchor = "<DeGrooteFregly2016Muscle name=\"bifemsh_r\">"
    assert text.count(anchor) == 1
    bad = text.replace(anchor, anchor + "\n" + element, 1)
    line = text[:text.index(anchor)].count("\n") + 2
    path = tmp_path / "bad.osim"
    path.write_text(bad)
    with pytest.raises(ModelFileError) as info:
        read_osim_muscles(path)
    msg = str(info.value)
    assert name in msg and valid in msg and "bifemsh_r" in msg, msg
    assert f"row {line}," in msg, msg


def test_implicit_mode_with_rigid_tendons_reads(case, tmp_path):
    """'implicit' is accepted where the tendon is rigid (the mode is unused); OsimSystem's
    compliant tendon refuses it."""
    text = case["file"].read_text()
    anchor = "<DeGrooteFregly2016Muscle name=\"bifemsh_r\">"
    start = text.index(anchor)
    flag = "<ignore_tendon_compliance>false</ignore_tendon_compliance>"
    at = text.index(flag, start)
    text = (text[:at] + "<ignore_tendon_compliance>true</ignore_tendon_compliance>"
            + text[at + len(flag):])
    path = tmp_path / "implicit.osim"
    path.write_text(text.replace(anchor, anchor + "<tendon_compliance_dynamics_mode>implicit"
                                 "</tendon_compliance_dynamics_mode>", 1))
    m = read_osim_muscles(path).muscle("bifemsh_r")
    assert m.ignore_tendon_compliance and m.tendon_compliance_dynamics_mode == "implicit"
    from musclesim.errors import UsageError
    with pytest.raises(UsageError, match="explicit"):
        OsimSystem(path, curves="file", tendon="compliant")
