"""OsimSystem's compliant-tendon Thelen2003Muscle against OpenSim 4.6 itself.

The system: ``OsimSystem(leg6dof9musc.osim, curves="file", tendon="compliant")`` (one leg, 9
Thelen2003Muscles with the file's curve properties, the patella coupled to the knee angle);
its state holds each normalised fibre length, and the fibre velocity is OpenSim's explicit
inverse of Thelen's force-velocity relation (``calcdlceN``), held at 0 where the fibre is at
its minimum length and would shorten (module doc of :mod:`musclesim.exchange.osim_muscle_laws`).
The oracle (:mod:`musclesim.exchange.opensim_oracle`, ``system_derivatives`` with
``ignore_tendon_compliance`` false) loads the same file in OpenSim 4.6, sets the coordinates
(dependent ones from the coupling), speeds, activations, excitations and fibre lengths (m)
and realizes to acceleration, in one child process.

States (:func:`_states`; three postures, speeds N(0, 1), the fibre lengths set about each
muscle's static equilibrium):

- ``near``: activations U(0.05, 0.9), fibres 0.97-1.03 x equilibrium;
- ``low``: activations 0, 0.005 (below the file's minimum_activation 0.01, so clamped) and
  U(0.01, 0.03);
- ``high``: activations U(0.8, 1), one 1.0 and one 1.3 (clamped to 1);
- ``shortening``: fibres 1.05-1.25 x equilibrium: the tendon slack or nearly so, a f_L f_V <=
  0 for 23 of 27 muscle-states, the shortening extrapolation (v <= -(0.25 + 0.75 a) v_max);
- ``lengthening``: fibres 0.85-0.95 x equilibrium: a stretched tendon, f_V beyond the
  threshold 0.95 Flen, the lengthening extrapolation (up to 1.2e3 m/s);
- ``tendon``: fibre lengths that put the tendon strain at -1e-4 (slack), 1e-4 (toe),
  e_toe -/+ 1e-4 (either side of the toe's end);
- ``minimum``: the pennated muscles at their minimum fibre length and 3 % below it (the
  length clamped), the tendon stretched: lengthening, so not held (with cos alpha_max = 0.1
  the extrapolated velocities reach 1.2e5 m/s, in OpenSim as here).

And a copy of the file (``long tendons``, :func:`_long_tendon_file`) whose pennated muscles
get a tendon so long that it is slack with the fibre at its minimum length: there the fibre
would shorten and OpenSim holds it (fibre velocity 0, f_V = 1), at and below the minimum.

Compared per state: every muscle's tendon force, fibre length (the clamped one,
``getFiberLength``), fibre velocity (``getFiberVelocity``) and fibre-length rate (the
derivative of OpenSim's ``fiber_length`` state, against OsimSystem's d(l_M/l_M0)/dt l_M0),
and every coordinate's acceleration (the patella's too, through the coupling). The static
equilibrium (:meth:`OsimSystem.fiber_equilibrium` and :meth:`OsimMuscle.equilibrium`) against
OpenSim's ``computeInitialFiberEquilibrium`` (``Model.equilibrateMuscles``, speeds 0) at
three postures and activations 0.005-1.

Measured (printed with ``-s``; each test's docstring has its numbers): tendon forces within
2.1e-10 N, fibre lengths exact, fibre velocities within 4.2e-13 of the state's largest (the
held ones exactly 0 in both), accelerations within 2.2e-12 of the state's largest; the static
equilibrium within OpenSim's own Newton tolerance (fibre lengths 5.0e-10 m, tendon forces
9.8e-9 F0). The whole file runs in about 5 s.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from musclesim.errors import UsageError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_system import OsimSystem, thelen_fiber_velocity
from musclesim.model.curve_sets import Thelen2003Curves

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")

FILE = Path(__file__).resolve().parents[1] / "assets" / "opensim_models" / "leg6dof9musc.osim"
POSTURES = (np.array([0.0, 0.9, 0.05, 0.4, -0.7, 0.1]),
            np.array([0.1, 0.95, -0.1, -0.2, -0.2, -0.25]),
            np.array([0.0, 0.9, 0.2, 1.0, -1.5, 0.3]))
GROUPS = ("near", "low", "high", "shortening", "lengthening", "tendon", "minimum")
EQ_ACTIVATIONS = (0.005, 0.05, 0.4, 1.0)


def _long_tendon_file(path: Path, system: OsimSystem) -> Path:
    """A copy of leg6dof9musc.osim whose pennated muscles' tendon slack length is l_MT(q0) -
    0.05 l_min (q0 the first posture): with the fibre at its minimum length l_min (cos alpha =
    cos alpha_max = 0.1) the tendon is slack."""
    tree = etree.parse(str(FILE))
    lmt = system.paths.lengths(POSTURES[0])[system._path_rows]
    for m, length in zip(system.muscles, lmt, strict=True):
        if m.parallelogram_height > 0.0:
            el = tree.find(f".//Thelen2003Muscle[@name='{m.name}']/tendon_slack_length")
            el.text = repr(float(length - 0.05 * m.minimum_fiber_length))
    tree.write(str(path))
    return path


def _opensim_state(system: OsimSystem, x: np.ndarray) -> dict:
    """The oracle's state of OsimSystem state x: every coordinate's value and speed (the
    dependent patella's from the coupling), activations, excitations (= activations) and
    fibre lengths in m."""
    sk, n, nm = system.skeleton, system.nq, len(system.muscles)
    qf, vf = sk.mobility_state(x[:n], x[n:2 * n])
    a, ln = x[2 * n:2 * n + nm], x[2 * n + nm:]
    return {"q": dict(zip(sk.mobility_names, map(float, qf), strict=True)),
            "u": dict(zip(sk.mobility_names, map(float, vf), strict=True)),
            "activations": {m.name: float(v) for m, v in zip(system.muscles, a, strict=True)},
            "excitations": {m.name: float(v) for m, v in zip(system.muscles, a, strict=True)},
            "fiber_lengths": {m.name: float(v * m.optimal_fiber_length)
                              for m, v in zip(system.muscles, ln, strict=True)}}


def _fiber_at_strain(system: OsimSystem, q: np.ndarray, strain: float) -> np.ndarray:
    """Normalised fibre lengths that put every tendon at ``strain``: l_M cos alpha = l_MT -
    l_Ts (1 + strain), l_M = sqrt(h^2 + that^2)."""
    lmt = system.paths.lengths(q)[system._path_rows]
    return np.array([math.hypot(m.parallelogram_height,
                                length - m.tendon_slack_length * (1.0 + strain))
                     / m.optimal_fiber_length
                     for m, length in zip(system.muscles, lmt, strict=True)])


def _states(system: OsimSystem) -> list[tuple[str, np.ndarray]]:
    """(group, state) pairs of the module doc."""
    rng = np.random.default_rng(2003)
    nm = len(system.muscles)
    pennated = np.array([m.parallelogram_height > 0.0 for m in system.muscles])
    lmin = np.array([m.minimum_fiber_length / m.optimal_fiber_length for m in system.muscles])
    out = []
    for q in POSTURES:
        def state(act, lm, q=q):
            return system.state(q, rng.normal(0.0, 1.0, system.nq), act, lm)

        act = rng.uniform(0.05, 0.9, nm)
        eq = system.fiber_equilibrium(q, act)
        out.append(("near", state(act, eq * rng.uniform(0.97, 1.03, nm))))
        low = rng.uniform(0.01, 0.03, nm)
        low[:2] = 0.0, 0.005
        out.append(("low", state(low, system.fiber_equilibrium(q, low)
                                 * rng.uniform(0.97, 1.03, nm))))
        high = rng.uniform(0.8, 1.0, nm)
        high[:2] = 1.0, 1.3
        out.append(("high", state(high, system.fiber_equilibrium(q, high)
                                  * rng.uniform(0.97, 1.03, nm))))
        out.append(("shortening", state(act, eq * rng.uniform(1.05, 1.25, nm))))
        out.append(("lengthening", state(act, eq * rng.uniform(0.85, 0.95, nm))))
        etoe = system.muscles[0].curves.tendon_toe_strain
        for strain in (-1e-4, 1e-4, etoe - 1e-4, etoe + 1e-4):
            out.append(("tendon", state(act, _fiber_at_strain(system, q, strain))))
        for factor in (1.0, 0.97):
            out.append(("minimum", state(act, np.where(pennated, factor * lmin, eq))))
    return out


def _case(long_tendons: bool, tmp: str) -> dict:
    """OsimSystem, its states and OpenSim's answer (one child process per model file)."""
    system = OsimSystem(FILE, curves="file", tendon="compliant")
    if long_tendons:
        file = _long_tendon_file(Path(tmp) / "leg6dof9musc_long_tendons.osim", system)
        long = OsimSystem(file, curves="file", tendon="compliant")
        pennated = np.array([m.parallelogram_height > 0.0 for m in long.muscles])
        lmin = np.array([m.minimum_fiber_length / m.optimal_fiber_length
                         for m in long.muscles])
        rng = np.random.default_rng(7)
        states = []
        for factor in (1.0, 0.97, 0.9):
            act = rng.uniform(0.05, 0.9, len(long.muscles))
            lm = np.where(pennated, factor * lmin, long.fiber_equilibrium(POSTURES[0], act))
            states.append(("held", long.state(POSTURES[0], rng.normal(0, 1.0, 6), act, lm)))
        system = long
    else:
        file = FILE
        states = _states(system)
    request = {"model": str(file),
               "system_derivatives": {"ignore_tendon_compliance": False,
                                      "states": [_opensim_state(system, x)
                                                 for _, x in states]}}
    if not long_tendons:
        request["muscle_equilibrium"] = {
            "states": [system.skeleton.coordinate_values(q) for q in POSTURES],
            "activations": list(EQ_ACTIVATIONS), "variant": {"ignore_tendon_compliance": False}}
    answer = opensim_evaluate(request)
    nm, n = len(system.muscles), system.nq
    rows = []
    for (group, x), row in zip(states, answer["system_derivatives"]["states"], strict=True):
        xdot = system.rhs(x, x[2 * n:2 * n + nm])
        outputs = system.outputs(x)
        lm0 = np.array([m.optimal_fiber_length for m in system.muscles])
        theirs = {key: np.array([row["muscles"][m.name][key] for m in system.muscles])
                  for key in ("tendon_force", "fiber_length", "fiber_velocity",
                              "force_velocity", "activation", "active_force_length")}
        theirs["fiber_rate"] = np.array([row["state_derivatives"][
            f"/forceset/{m.name}/fiber_length"] for m in system.muscles])
        theirs["udot"] = np.array([row["udot"][c] for c in system.skeleton.mobility_names])
        ours = {"tendon_force": outputs["tendon_forces"],
                "fiber_length": outputs["fiber_lengths"] * lm0,
                "fiber_rate": xdot[2 * n + nm:] * lm0,
                "udot": system.skeleton.mobility_acceleration(x[:n], x[n:2 * n],
                                                              xdot[n:2 * n])}
        rows.append({"group": group, "x": x, "ours": ours, "theirs": theirs})
    return {"system": system, "answer": answer, "rows": rows}


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> dict:
    return _case(False, str(tmp_path_factory.mktemp("thelen")))


@pytest.fixture(scope="module")
def held(tmp_path_factory) -> dict:
    return _case(True, str(tmp_path_factory.mktemp("thelen_long")))


def _worst(case: dict, key: str, relative_to: str | None = None) -> dict[str, float]:
    """Per group: max |ours - theirs| (N, m, m/s or rad/s^2), over the state's largest
    |theirs| (at least 1e-3) when ``relative_to`` is "state"."""
    out: dict[str, float] = {}
    for r in case["rows"]:
        d = np.abs(r["ours"][key] - r["theirs"][key])
        if relative_to == "state":
            d = d / max(np.abs(r["theirs"][key]).max(), 1e-3)
        out[r["group"]] = max(out.get(r["group"], 0.0), float(d.max()))
    return out


@needs_opensim
def test_oracle_model_is_ours(case, held):
    sd = case["answer"]["system_derivatives"]
    assert set(sd["classes"]) == {"Thelen2003Muscle"}
    assert not any(sd["ignore_tendon_compliance"])
    assert sd["muscles"] == case["system"].muscle_names
    assert all(f"/forceset/{m}/fiber_length" in sd["state_variables"] for m in sd["muscles"])
    assert sd["minimum_activation"] == [m.minimum_activation for m in case["system"].muscles]
    for r in case["rows"]:  # OpenSim's getActivation: the state clamped to [0.01, 1]
        np.testing.assert_array_equal(r["theirs"]["activation"],
                                      np.clip(r["x"][12:21], 0.01, 1.0))


@needs_opensim
def test_every_branch_is_reached(case, held):
    """OpenSim's force-velocity multiplier f_V = (f_T/cos alpha - f_PE)/(a f_L) tells which
    branch of calcdlceN each muscle is on: the shortening extrapolation (f_V <= 0), Thelen's
    shortening (0 < f_V <= 1) and lengthening (1 < f_V < 0.95 Flen) hyperbolas, the lengthening
    extrapolation (f_V >= 0.95 Flen); and the held fibre (f_V = 1 exactly, velocity 0).
    Measured: 68, 89, 41 and 99 muscle-states; at least 10 of each asserted."""
    c = case["system"].muscles[0].curves
    top = c.fv_linear_extrap_threshold * c.flen
    fv = np.concatenate([r["theirs"]["force_velocity"] for r in case["rows"]])
    counts = {"below": int((fv <= 0).sum()), "shortening": int(((fv > 0) & (fv <= 1)).sum()),
              "lengthening": int(((fv > 1) & (fv < top)).sum()), "above": int((fv >= top).sum())}
    print(f"\nbranches (muscle-states): {counts}")
    assert min(counts.values()) >= 10
    for r in held["rows"]:
        pennated = np.array([m.parallelogram_height > 0 for m in held["system"].muscles])
        assert np.all(r["theirs"]["fiber_velocity"][pennated] == 0.0)
        assert np.all(r["theirs"]["force_velocity"][pennated] == 1.0)
    pennated = np.array([m.parallelogram_height > 0 for m in case["system"].muscles])
    for r in case["rows"]:  # at (or below) the minimum with a stretched tendon: not held
        if r["group"] == "minimum":
            assert np.all(r["theirs"]["fiber_velocity"][pennated] > 0.0)
            assert np.all(r["ours"]["fiber_rate"][pennated] > 0.0)


@needs_opensim
def test_tendon_forces(case, held):
    """F_T = F0 f_T(l_T/l_Ts), l_T = l_MT - l_M cos alpha with l_M the clamped fibre length:
    the same formula as OpenSim's; the difference is the path length's last bits (1e-16 m)
    times the tendon stiffness (up to 1.2e6 N/m). Measured: 2.1e-10 N at most (forces up to
    1.2e4 N); asserted 1e-9 N."""
    worst = _worst(case, "tendon_force") | {"held": max(_worst(held, "tendon_force").values())}
    print(f"\ntendon forces, max |ours - OpenSim| [N]: {worst}")
    assert max(worst.values()) < 1e-9


@needs_opensim
def test_fiber_lengths(case, held):
    """The fibre length OpenSim uses (``getFiberLength``: the state clamped at the minimum
    fibre length) is OsimSystem's ``fiber_lengths`` output: exact."""
    worst = _worst(case, "fiber_length") | {"held": max(_worst(held, "fiber_length").values())}
    print(f"\nfibre lengths, max |ours - OpenSim| [m]: {worst}")
    assert max(worst.values()) == 0.0


@needs_opensim
def test_fiber_velocities_and_fiber_length_rates(case, held):
    """OsimSystem's fibre-length rate x l_M0 against OpenSim's fibre velocity and against the
    derivative of its fiber_length state (the same number in OpenSim). Measured: within
    4.2e-13 of the state's largest |v_M| (at least 1e-3 m/s) in every group, each muscle's
    within 1.6e-11 of its own |v_M| (at least 1e-3 m/s; near equilibrium v_M is a small
    difference of forces), 3.1e-10 m/s absolute at most; the held fibres exactly 0 in both,
    the others of those states within 1e-14 m/s. Asserted 1e-11 of the state's largest and
    1e-9 of each muscle's own."""
    for r in case["rows"] + held["rows"]:
        np.testing.assert_array_equal(r["theirs"]["fiber_velocity"], r["theirs"]["fiber_rate"])
    worst = _worst(case, "fiber_rate", "state")
    worst["held"] = max(_worst(held, "fiber_rate", "state").values())
    absolute = max(_worst(case, "fiber_rate").values())
    print(f"\nfibre velocities, max |ours - OpenSim| / state max: {worst}; "
          f"absolute {absolute:.3g} m/s")
    assert max(worst.values()) < 1e-11
    for r in case["rows"] + held["rows"]:
        v, theirs = r["ours"]["fiber_rate"], r["theirs"]["fiber_velocity"]
        assert np.all(np.abs(v - theirs) <= 1e-9 * np.maximum(np.abs(theirs), 1e-3))
    for r in held["rows"]:
        pennated = np.array([m.parallelogram_height > 0 for m in held["system"].muscles])
        assert np.all(r["ours"]["fiber_rate"][pennated] == 0.0)


@needs_opensim
def test_accelerations(case, held):
    """Every coordinate's acceleration (the patella angle's through the coupling) against
    OpenSim's ``getAccelerationValue``, relative to the state's largest. Measured: 2.2e-12
    (the ``tendon`` states), 1.4e-13 or less in the other groups; asserted 1e-11."""
    worst = _worst(case, "udot", "state") | {"held": max(_worst(held, "udot", "state").values())}
    print(f"\naccelerations, max |ours - OpenSim| / state max: {worst}")
    assert max(worst.values()) < 1e-11


@needs_opensim
def test_static_equilibrium(case):
    """OsimSystem.fiber_equilibrium and OsimMuscle.equilibrium (both solved to the last bit)
    against OpenSim's computeInitialFiberEquilibrium, whose Newton iteration stops once
    |F_M cos alpha - F_T| < 1e-8 F0. So OpenSim's fibre length must make that residual, by
    our curves, below 1e-8 F0, and ours lie within 1e-8 F0 over the musculotendon stiffness
    of it. Measured: residuals at OpenSim's lengths up to ~1e-8 F0 (OpenSim stops just
    inside its tolerance), fibre lengths within 5.1e-10 m (at activation 0.005 -> 0.01, where
    the fibre is softest), tendon forces within 9.8e-9 F0; asserted 1.05e-8 F0, 2e-9 m and
    1.05e-8 F0. At activation 0.005, below the minimum 0.01, OpenSim's equilibrium uses the
    clamped 0.01 (its getActivation is 0.01), as OsimSystem does."""
    system = case["system"]
    rows = case["answer"]["muscles_equilibrium"]["states"]
    assert len(rows) == len(POSTURES) * len(EQ_ACTIVATIONS)
    worst = {"residual": 0.0, "OsimSystem": 0.0, "OsimMuscle": 0.0, "tendon": 0.0}
    for i, row in enumerate(rows):
        q = POSTURES[i // len(EQ_ACTIVATIONS)]
        a = row["activation"]
        assert "error" not in row
        ours = system.fiber_equilibrium(q, np.full(len(system.muscles), a))
        lmt = system.paths.lengths(q)[system._path_rows]
        for k, m in enumerate(system.muscles):
            theirs = row["muscles"][m.name]
            assert theirs["activation"] == max(a, m.minimum_activation)
            eq = m.equilibrium(lmt[k], a)
            residual = m._residual(np.array([lmt[k]]), np.array([theirs["fiber_length"]]),
                                   np.array([theirs["activation"]]))
            worst["residual"] = max(worst["residual"],
                                    abs(float(residual[0])) / m.max_isometric_force)
            worst["OsimSystem"] = max(worst["OsimSystem"], abs(
                ours[k] * m.optimal_fiber_length - theirs["fiber_length"]))
            worst["OsimMuscle"] = max(worst["OsimMuscle"],
                                      abs(float(eq.fiber_length) - theirs["fiber_length"]))
            worst["tendon"] = max(worst["tendon"], abs(
                float(eq.tendon_force) - theirs["tendon_force"]) / m.max_isometric_force)
        x = system.state(q, None, a, ours)
        assert np.abs(system.outputs(x)["static_fiber_rates"]).max() < 1e-9
    print(f"\nequilibrium vs computeInitialFiberEquilibrium: residual at OpenSim's lengths "
          f"{worst['residual']:.3g} F0, fibre lengths {worst['OsimSystem']:.3g} m "
          f"(OsimSystem), {worst['OsimMuscle']:.3g} m (OsimMuscle), tendon forces "
          f"{worst['tendon']:.3g} F0")
    assert worst["residual"] < 1.05e-8
    assert max(worst["OsimSystem"], worst["OsimMuscle"]) < 2e-9
    assert worst["tendon"] < 1.05e-8


def test_thelen_inverse_matches_the_curve_set():
    """OpenSim's calcdlceN (on a f_L f_V, in casadi) and Thelen2003Curves'
    force_velocity_inverse (on f_V) are one function, on every branch and at the kinks; and
    its forward force_velocity undoes it."""
    import casadi as ca

    c = Thelen2003Curves(fmax_tendon_strain=0.033, kshape_active=0.5, kshape_passive=4.0,
                         af=0.3, flen=1.8)
    a, fal, fv = ca.SX.sym("a"), ca.SX.sym("fal"), ca.SX.sym("fv")
    f = ca.Function("v", [a, fal, fv], [thelen_fiber_velocity(c, a, fal, a * fal * fv)])
    top = c.fv_linear_extrap_threshold * c.flen
    fvs = np.r_[np.linspace(-0.5, 2.2, 271), 0.0, 1.0, top]
    for act in (0.01, 0.3, 1.0):
        for falv in (0.2, 1.0):
            ours = np.array([float(f(act, falv, x)) for x in fvs])
            np.testing.assert_allclose(ours, c.force_velocity_inverse(fvs, activation=act),
                                       rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(c.force_velocity(ours, activation=act), fvs,
                                       rtol=1e-12, atol=1e-13)


def test_thelen_needs_its_own_curves_for_a_compliant_tendon():
    """With curves='degroote2016' a Thelen muscle has no damping and no explicit inverse of
    its own: refused, naming curves='file'."""
    with pytest.raises(UsageError, match="curves='file'"):
        OsimSystem(FILE, tendon="compliant")
    s = OsimSystem(FILE, curves="file", tendon="compliant")
    assert s.state_names[-1] == "norm_fiber_length/tib_ant_r"
