"""OsimSystem with DynamicJumperModel.osim's two force classes that it used to refuse,
``CoordinateLimitForce`` and ``HuntCrossleyForce``, against OpenSim 4.6
(docs/dynamic-jumper-model.md).

The model: the synthetic jumper-like model of tests/test_osim_dynamic_jumper.py (:data:`MODEL`
there: a pelvis on six axes, hip, a knee with coupler-driven translations and patella, an
ankle about an oblique axis, locked subtalar and mtp, a HuntCrossleyForce of a ContactHalfSpace
and two ContactSpheres, the file's KneeLimit) with five more CoordinateLimitForces
(:data:`LIMITS`): on the hip (asymmetric stiffnesses), on the pelvis translation tx (a
translational coordinate: metres, N/m), on the patella angle (a coordinate coupled to the knee
by a constraint, with ``compute_dissipation_energy``), on the locked subtalar coordinate, and
one on the ankle with ``appliesForce`` false. Its Thelen2003Muscles do not apply force here
(``appliesForce`` false in our copy, removed from OpenSim's), so the skeleton, the limit forces
and the contacts are all that acts; the compliant Thelen muscles are checked against OpenSim in
tests/test_osim_thelen_compliant.py.

States (:data:`REGIONS`, :data:`STATES`): each limited coordinate set in turn beyond its
lower transition, inside it, between the limits, inside the upper transition and beyond it
(the knee not beyond its lower transition; the patella angle follows the knee), with speeds
N(0, 1) (one state at rest, one slow enough that the contact slip is below the transition
velocity); the pelvis height puts the lowest contact sphere 0.5-4 mm into the platform (one
state clear of it, one lifting it out so fast that f <= 0). OpenSim answers the
``jumper_system_derivatives`` request of :mod:`musclesim.exchange.opensim_oracle` (the file's
own forces as written).

Measured (printed with ``-s``): the limit forces and their dissipated power equal to
``calcLimitForce`` / ``getPowerDissipation`` exactly (0 difference); the pair forces within
1.5e-13 of the largest record value; the limit forces' and the contacts' generalised forces
within 3.5e-14 and 1.6e-13 of G^T M (udot_on - udot_off); every coordinate's acceleration
(dependent ones included) within 4.5e-15 to 9.3e-13 of the state's largest. Asserted: 1e-13,
1e-12, 1e-10 and 1e-11.

OsimSystem's refusal of the other force classes is checked here too (two of them, in file
order), and each rule on a CoordinateLimitForce's properties.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from test_osim_dynamic_jumper import MODEL

from musclesim.errors import ModelFileError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_contact import body_point_kinematics, hunt_crossley_contact_forces
from musclesim.exchange.osim_system import MODELLED_FORCES, OsimSystem

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")


def _limit(name, coordinate, upper_k, upper, lower_k, lower, damping, transition, extra=""):
    return (f'<CoordinateLimitForce name="{name}">{extra}<coordinate>{coordinate}</coordinate>'
            f"<upper_stiffness>{upper_k}</upper_stiffness><upper_limit>{upper}</upper_limit>"
            f"<lower_stiffness>{lower_k}</lower_stiffness><lower_limit>{lower}</lower_limit>"
            f"<damping>{damping}</damping><transition>{transition}</transition>"
            "</CoordinateLimitForce>")


LIMITS = "".join([
    _limit("HipLimit", "hip_flex", 35, 60, 12, -30, 0.4, 15),
    _limit("SlideLimit", "tx", 800, 0.2, 300, -0.1, 40, 0.05),
    _limit("PatellaLimit", "pat_angle", 5, 5, 7, -5, 0.1, 4,
           "<compute_dissipation_energy>true</compute_dissipation_energy>"),
    _limit("SubtalarLimit", "subtalar", 3, 10, 3, -10, 0.2, 8),
    _limit("AnkleLimitOff", "ankle", 9, 10, 9, -10, 0.3, 5,
           "<appliesForce>false</appliesForce>"),
])
#: the coordinate of each limit force set directly by the states (its own units: deg or m)
#: and its value in the five regions: beyond the lower transition, inside it, between the
#: limits, inside the upper transition, beyond it
REGIONS = {"knee": [-129.0, -121.0, -60.0, 4.0, 17.0],
           "hip_flex": [-50.0, -38.0, 10.0, 67.0, 80.0],
           "tx": [-0.2, -0.12, 0.05, 0.22, 0.3],
           "ankle": [-17.0, -12.0, 3.0, 13.0, 20.0]}
#: per state: (region offset, speed scale, depth of the lowest sphere [m] or None: clear,
#: upward speed added to the pelvis [m/s]: 4 m/s lifts the sphere out faster than
#: 1/(1.5 c), so f = f_H (1 + 1.5 c v_n) < 0 and OpenSim applies no force)
STATES = [(0, 1.0, 2e-3, 0.0), (1, 1.0, 5e-4, 0.0), (2, 0.0, 1e-3, 0.0),
          (3, 1.0, 4e-3, 0.0), (4, 1.0, None, 0.0), (2, 0.02, 3e-3, 0.0),
          (3, 1.0, 1.5e-3, 0.0), (0, 0.3, 2e-3, 4.0)]


def _text() -> str:
    text = MODEL.replace("</CoordinateLimitForce>\n  </objects>",
                         "</CoordinateLimitForce>" + LIMITS + "\n  </objects>", 1)
    assert text != MODEL
    return text


def rel(x, ref) -> float:
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(x - ref))) / scale if scale > 0 else float(np.max(np.abs(x)))


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    root = tmp_path_factory.mktemp("jumper_system")
    path = root / "jumper_limits.osim"  # OpenSim's: the muscles removed in the request
    path.write_text(_text(), encoding="utf-8")
    ours = root / "jumper_limits_no_muscles.osim"
    ours.write_text(_text().replace("</Thelen2003Muscle>",
                                    "<appliesForce>false</appliesForce></Thelen2003Muscle>"),
                    encoding="utf-8")
    system = OsimSystem(ours)
    sk = system.skeleton
    coords = system.coordinate_names
    rng = np.random.default_rng(20)
    states = []
    for offset, speed, depth, lift in STATES:
        qi = np.array([rng.uniform(-0.3, 0.3) for _ in coords])
        for k, (c, values) in enumerate(REGIONS.items()):
            value = values[(offset + k) % 5]
            qi[coords.index(c)] = value if c == "tx" else np.deg2rad(value)
        vi = speed * rng.normal(size=system.nq)
        vi[coords.index("ty")] += lift
        heights = [body_point_kinematics(sk, qi, p.body, p.location)[0][1] - p.radius
                   for p in system.hunt_crossley]  # the platform is y = 0
        qi[coords.index("ty")] += (0.02 if depth is None else -depth) - min(heights)
        states.append((qi, vi))
    answer = None
    if HAS_OPENSIM:
        rows = []
        for qi, vi in states:
            q, v = sk.mobility_state(qi, vi)
            rows.append({"q": dict(zip(sk.mobility_names, q.tolist(), strict=True)),
                         "u": dict(zip(sk.mobility_names, v.tolist(), strict=True))})
        answer = opensim_evaluate({"model": str(path), "jumper_system_derivatives": {
            "muscles": False, "states": rows}})["jumper_system_derivatives"]
    outs = [system.outputs(system.state(qi, vi)) for qi, vi in states]
    return {"system": system, "states": states, "answer": answer, "outputs": outs}


def test_reads_every_limit_force(case):
    system = case["system"]
    by_name = {lf.name: lf for lf in system.limit_forces}
    assert list(by_name) == ["KneeLimit", "HipLimit", "SlideLimit", "PatellaLimit",
                             "SubtalarLimit", "AnkleLimitOff"]
    knee, slide, patella = by_name["KneeLimit"], by_name["SlideLimit"], by_name["PatellaLimit"]
    assert (knee.upper_stiffness, knee.upper_limit, knee.lower_stiffness, knee.lower_limit,
            knee.damping, knee.transition) == (20, 0, 20, -120, 0.25, 10)
    assert knee.motion_type == "rotational" and knee.scale == pytest.approx(np.pi / 180)
    assert slide.motion_type == "translational" and slide.scale == 1.0
    assert patella.compute_dissipation_energy and not by_name["AnkleLimitOff"].applies_force
    assert knee.line is not None and system.muscles == []
    assert [(p.name, p.sphere) for p in system.hunt_crossley] == [("foot", "heel"),
                                                                  ("foot", "toe")]
    assert {"HuntCrossleyForce", "CoordinateLimitForce"} <= set(MODELLED_FORCES)


@needs_opensim
def test_motion_types_are_opensims(case):
    answer, system = case["answer"], case["system"]
    for lf in system.limit_forces:
        assert answer["motion_types"][lf.coordinate] == lf.motion_type, lf.name
    assert answer["applies_force"] == {**{lf.name: lf.applies_force
                                          for lf in system.limit_forces}, "foot": True}


@needs_opensim
def test_limit_forces_and_power(case):
    """Each limit force's value and dissipated power = OpenSim's calcLimitForce and
    getPowerDissipation (the one with compute_dissipation_energy: its dissipatedEnergy
    derivative too), in every region; the ankle's, which does not apply, is still computed."""
    system, answer = case["system"], case["answer"]
    names = [lf.name for lf in system.limit_forces]
    f_err, p_err, regions = 0.0, 0.0, set()
    for (qi, _), out, row in zip(case["states"], case["outputs"], answer["states"],
                                 strict=True):
        theirs = np.array([row["limit_forces"][n] for n in names])
        power = np.array([row["limit_powers"][n] for n in names])
        f_err = max(f_err, rel(out["limit_forces"], theirs))
        p_err = max(p_err, rel(out["limit_powers"], power))
        assert row["dissipated_energy_rates"]["PatellaLimit"] == pytest.approx(
            out["limit_powers"][names.index("PatellaLimit")], rel=1e-13, abs=1e-300)
        assert [row["record"][n][0] for n in names] == theirs.tolist()  # its record value
        for lf in system.limit_forces:
            if lf.coordinate in system.coordinate_names:
                q = qi[system.coordinate_names.index(lf.coordinate)] / lf.scale
                t = lf.transition
                regions.add((lf.name, int(np.digitize(q, [lf.lower_limit - t, lf.lower_limit,
                                                          lf.upper_limit, lf.upper_limit + t]))))
    print(f"limit forces {f_err:.1e}, dissipated power {p_err:.1e} (relative to the largest)")
    for name in ("KneeLimit", "HipLimit", "SlideLimit", "AnkleLimitOff"):
        want = {0, 1, 2, 3, 4} - ({0} if name == "KneeLimit" else set())
        assert {r for n, r in regions if n == name} >= want, name
    assert f_err <= 1e-13 and p_err <= 1e-13


@needs_opensim
def test_contact_forces(case):
    """Each pair's force on its sphere = the record value of its sphere geometry (the heel
    and the toe are alone on their bodies): contact, slip below / above the transition
    velocity, zero slip, clear of the platform, and in the platform but leaving it so fast
    that f <= 0 (no force in either); the casadi law = the numpy one of osim_contact."""
    system, answer = case["system"], case["answer"]
    worst, touching, slips, separating = 0.0, 0, [], 0
    for (qi, vi), out, row in zip(case["states"], case["outputs"], answer["states"],
                                  strict=True):
        st = hunt_crossley_contact_forces(system.skeleton, system.hunt_crossley, qi, vi)
        for pair, c, v, w, P, F in zip(system.hunt_crossley, st.centres, st.velocities,
                                       st.omegas, st.points, st.forces, strict=True):
            if F.any():
                slip = -(v + np.cross(w, P - c))
                slips.append(float(np.hypot(slip[0], slip[2])) / pair.transition_velocity)
        rec = np.array(row["record"]["foot"]).reshape(3, 6)  # platform, heel, toe
        mine = out["hunt_crossley_forces"]
        np.testing.assert_allclose(mine, st.forces, rtol=0, atol=1e-12 * max(
            1.0, float(np.max(np.abs(st.forces)))))  # the casadi law = the numpy one
        scale = float(np.max(np.abs(rec[:, :3])))
        if scale == 0.0:
            assert not mine.any()
            separating += int(any(p.radius > c[1] for p, c in zip(
                system.hunt_crossley, st.centres, strict=True)))  # in, yet no force
            continue
        touching += 1
        worst = max(worst, float(np.max(np.abs(mine - rec[1:, :3]))) / scale)
        np.testing.assert_allclose(-mine.sum(axis=0), rec[0, :3], rtol=0, atol=1e-12 * scale)
    print(f"HuntCrossleyForce pair forces: {worst:.1e} of the largest record value; "
          f"{len(slips)} pairs pushing, slip / v_tr " + ", ".join(f"{r:.2g}" for r in slips))
    assert touching == len(STATES) - 2 and separating == 1
    assert min(slips) == 0.0 and any(0 < r < 1 for r in slips) and max(slips) > 1
    assert worst <= 1e-12


def _independent(system, answer, u_vector) -> np.ndarray:
    """Simbody u-order generalised forces as forces on the independent coordinates (G^T)."""
    sk = system.skeleton
    full = np.zeros(sk.coupled().multibody.nv)
    model = sk.model
    for c in sk.mobility_names:
        joint = model.joints[model.getJointId(sk.joint_of_coordinate[c])]
        full[int(joint.idx_v)] = u_vector[answer["u_index"][c]]
    return full


@needs_opensim
def test_generalised_forces(case):
    """tau of the limit forces that OpenSim can switch (all but PatellaLimit, whose
    compute_dissipation_energy OpenSim 4.6 cannot evaluate switched off) and of the contacts
    = G^T M (udot_on - udot_off) in the independent coordinates."""
    system, answer = case["system"], case["answer"]
    sk = system.skeleton
    cm = sk.coupled()
    assert answer["switched"]["CoordinateLimitForce"] == [
        lf.name for lf in system.limit_forces if lf.name != "PatellaLimit"]
    patella = [lf.name for lf in system.limit_forces].index("PatellaLimit")
    joint = sk.model.joints[sk.model.getJointId(sk.joint_of_coordinate["pat_angle"])]
    lim_err, hc_err = 0.0, 0.0
    for (qi, _), out, row in zip(case["states"], case["outputs"], answer["states"],
                                 strict=True):
        G = np.asarray(cm.coupling_jacobian(qi), float)
        e = np.zeros(cm.multibody.nv)
        e[int(joint.idx_v)] = out["limit_forces"][patella]
        mine = out["tau_limits"] - G.T @ e
        theirs = G.T @ _independent(system, answer, row["mass_udot"]["CoordinateLimitForce"])
        lim_err = max(lim_err, rel(mine, theirs))
        theirs = G.T @ _independent(system, answer, row["mass_udot"]["HuntCrossleyForce"])
        hc_err = max(hc_err, rel(out["tau_hunt_crossley"], theirs))
    print(f"generalised forces: limit forces {lim_err:.1e}, contacts {hc_err:.1e}")
    assert lim_err <= 1e-10 and hc_err <= 1e-10


@needs_opensim
def test_accelerations(case):
    """Every coordinate's acceleration (the dependent ones through the couplings) = OpenSim's
    getAccelerationValue with every force of the file as written."""
    system, answer = case["system"], case["answer"]
    sk, n = system.skeleton, system.nq
    errs = []
    for (qi, vi), row in zip(case["states"], answer["states"], strict=True):
        qdd = system.rhs(system.state(qi, vi), np.zeros(0))[n:2 * n]
        mine = sk.mobility_acceleration(qi, vi, qdd)
        errs.append(rel(mine, [row["udot"][c] for c in sk.mobility_names]))
    print("accelerations: " + ", ".join(f"{e:.1e}" for e in errs))
    assert max(errs) <= 1e-11


def test_derivatives_are_finite_at_the_switches(case):
    """The right-hand side's Jacobian at a state in contact, at rest (zero slip) and with
    every limit force inside a transition or past it: finite everywhere."""
    system = case["system"]
    qi, _ = case["states"][2]  # the state at rest, in contact
    J = np.asarray(system.jacobian_function(system.state(qi), np.zeros(0)), float)
    assert np.all(np.isfinite(J))
    out = system.outputs(system.state(qi))
    assert np.any(out["hunt_crossley_forces"] != 0)


def test_extras_name_pairs_and_limits(case):
    system = case["system"]
    X = np.array([system.state(qi, vi) for qi, vi in case["states"][:2]])
    extra = system.extras(X, np.zeros((2, 0)))
    assert "contact/foot/heel/Fy" in extra and "contact/foot/toe/Fx" in extra
    assert "limit_force/KneeLimit" in extra and extra["limit_force/HipLimit"].shape == (2,)


def _with_limit(tmp_path, body: str):
    text = MODEL.replace(
        '<CoordinateLimitForce name="KneeLimit"><coordinate>knee</coordinate>',
        f'<CoordinateLimitForce name="KneeLimit">{body}', 1)
    start = text.index('<CoordinateLimitForce name="KneeLimit">')
    end = text.index("</CoordinateLimitForce>", start)
    text = text[:start] + f'<CoordinateLimitForce name="KneeLimit">{body}' + text[end:]
    path = tmp_path / "bad.osim"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("body", "words"), [
    ("<coordinate>kne</coordinate>", ["'kne' is not a coordinate", "knee"]),
    ("<coordinate>knee</coordinate><upper_stiffness>0</upper_stiffness>",
     ["<upper_stiffness> = 0", "a number > 0"]),
    ("<coordinate>knee</coordinate><transition>-1</transition>",
     ["<transition> = -1", "a number > 0"]),
    ("<coordinate>knee</coordinate><damping>-0.1</damping>", ["<damping>", ">= 0"]),
    ("<coordinate>knee</coordinate><lower_limit>5</lower_limit><upper_limit>1</upper_limit>",
     ["lower_limit 5 is above upper_limit 1"]),
    ("<coordinate>knee</coordinate><stiffness>3</stiffness>", ["<stiffness>", "upper_limit"]),
    ("<coordinate>tilt</coordinate>", None),
])
def test_limit_force_properties_are_checked(tmp_path, body, words):
    path = _with_limit(tmp_path, body)
    if words is None:  # valid: a CustomJoint rotation (not a Free/Ball joint's)
        assert OsimSystem(path).limit_forces[0].coordinate == "tilt"
        return
    with pytest.raises(ModelFileError) as err:
        OsimSystem(path)
    text = str(err.value)
    assert "KneeLimit" in text and ", row " in text and "valid:" in text
    for w in words:
        assert w in text, (w, text)


def test_other_forces_are_still_refused(tmp_path):
    """The refusal stays for every class OsimSystem does not model, in file order."""
    text = MODEL.replace(
        "<HuntCrossleyForce name=\"foot\">",
        '<ExpressionBasedCoordinateForce name="spring"><coordinate>knee</coordinate>'
        "<expression>-10*q</expression></ExpressionBasedCoordinateForce>"
        '<PointActuator name="push"><body>pelvis</body></PointActuator>'
        "<HuntCrossleyForce name=\"foot\">", 1)
    path = tmp_path / "refused.osim"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelFileError) as err:
        OsimSystem(path)
    text = str(err.value)
    assert "2 force(s)" in text and text.index("'spring'") < text.index("'push'")
    assert "HuntCrossleyForce name='foot'" not in text and "KneeLimit" not in text
