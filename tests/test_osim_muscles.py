"""musclesim.exchange.osim_muscles (muscle parameters and static equilibrium of any .osim)
against OpenSim 4.6.

Models: gait10dof18musc (18 Millard2012EquilibriumMuscle, damped, active-force-length minimum
value 0) and leg6dof9musc (9 Thelen2003Muscle with non-default FmaxTendonStrain, KshapeActive,
KshapePassive, Af, Flen). At 6 postures per model (independent coordinates uniform in their
ranges) x activations 0.05 and 0.6, OpenSim in a child process (the oracle's ``muscles``
request: setActivation, ``Model.equilibrateMuscles``, realizeDynamics) gives each muscle's
fibre length, pennation angle, tendon force and force multipliers; musclesim solves the same
equilibrium at the musculotendon lengths of osim_paths (equal to OpenSim's to 1e-13 here).

Why not to rounding: OpenSim stops its Newton iteration once |fibre force along the tendon -
tendon force| < 1e-8 F0 (both classes' computeInitialFiberEquilibrium); musclesim solves to the
last bit. So the check that matters is that OpenSim's solution satisfies musclesim's
equilibrium equation within OpenSim's tolerance (asserted; measured 9.7e-9 F0 gait10dof18musc,
8.8e-9 F0 leg6dof9musc), and the tendon forces then differ by at most about that (asserted
2e-8 F0; measured 8.2e-9 / 8.7e-9 F0). Fibre lengths differ by that tolerance over the
musculotendon stiffness: relative 4.9e-9 / 8.3e-9 where the tendon carries >= 1 % F0, but up
to 1.1e-5 near a slack tendon, where the tendon's toe region is nearly flat (iliopsoas_l
carrying 2e-8 F0); pennation angles 3.7e-6 / 9.2e-9 rad, f_L and f_PE 1.4e-8 / 3.8e-9. Where
the fibre is held at its minimum length (no equilibrium above it: 36 of 216 gait10dof18musc
cases, 2 of 108 leg6dof9musc), OpenSim holds it at the same length.

Variants (gait10dof18musc, OpenSim's muscles changed in a copy of the model): undamped
(fiber_damping 0: OpenSim raises the active curve's minimum to 0.1; its equilibrateMuscles
throws at 5 of the 12 posture-activation pairs, where a muscle reaches its minimum length; the
other 7 agree as the damped model does: residual 9.7e-9 F0, tendon force 8.8e-9 F0) and rigid
tendon (ignore_tendon_compliance; closed form: tendon force 1.1e-14 F0, fibre length 6.5e-15
relative).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from musclesim.errors import ModelFileError, UsageError
from musclesim.exchange.opensim_oracle import opensim_evaluate
from musclesim.exchange.osim_muscles import OPENSIM_TOLERANCE, OsimMuscles, read_osim_muscles
from musclesim.exchange.osim_paths import read_osim_paths

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="opensim is not installed")

MODELS = Path(__file__).resolve().parents[1] / "assets" / "opensim_models"
CASES = ["gait10dof18musc", "leg6dof9musc"]
N_STATES = 6
ACTIVATIONS = [0.05, 0.6]


def _setup(name: str, variant: dict | None = None) -> dict:
    file = MODELS / f"{name}.osim"
    muscles = read_osim_muscles(file)
    if variant:
        muscles = OsimMuscles(muscles.source, [m.variant(**variant) for m in muscles.muscles])
    paths = read_osim_paths(file)
    sk = paths.skeleton
    rng = np.random.default_rng(7)
    qis = [np.array([rng.uniform(*sk.coordinates[c].range) for c in sk.coordinate_names])
           for _ in range(N_STATES)]
    lengths = np.repeat(np.array([paths.lengths(qi) for qi in qis]), len(ACTIVATIONS), axis=0)
    acts = np.tile(ACTIVATIONS, N_STATES)[:, None]
    answer = None
    if HAS_OPENSIM:
        states = [dict(zip(sk.mobility_names, sk.mobility_state(qi)[0].tolist(), strict=True))
                  for qi in qis]
        answer = opensim_evaluate({"model": str(file), "muscle_equilibrium": {
            "states": states, "activations": ACTIVATIONS, "variant": variant or {}}}
                                  )["muscles_equilibrium"]
    assert paths.names == muscles.names
    return {"name": name, "muscles": muscles, "lengths": lengths, "acts": acts,
            "mine": muscles.equilibria(lengths, acts), "answer": answer}


@pytest.fixture(scope="module", params=CASES)
def case(request) -> dict:
    return _setup(request.param)


def _compare(case: dict) -> dict[str, float]:
    """Worst differences over every muscle, posture and activation OpenSim equilibrated."""
    worst = {"residual": 0.0, "tendon_force": 0.0, "fiber_length": 0.0,
             "fiber_length_loaded": 0.0, "pennation_angle": 0.0, "multipliers": 0.0,
             "clamped": 0, "skipped": 0}
    rows = case["answer"]["states"]
    for m, eq in zip(case["muscles"].muscles, case["mine"], strict=True):
        f0 = m.max_isometric_force
        for k, row in enumerate(rows):
            if "error" in row:
                worst["skipped"] += 1
                continue
            o = row["muscles"][m.name]
            assert abs(o["length"] - case["lengths"][k, case["muscles"].names.index(m.name)]
                       ) <= 1e-12 * o["length"]
            if eq.at_minimum_fiber_length[k]:
                worst["clamped"] += 1
                assert o["fiber_length"] == pytest.approx(m.minimum_fiber_length, rel=1e-15)
            elif not m.ignore_tendon_compliance:
                res = m._residual(np.array([o["length"]]), np.array([o["fiber_length"]]),
                                  eq.activation[k:k + 1])[0]
                worst["residual"] = max(worst["residual"], abs(res) / f0)
            dl = abs(eq.fiber_length[k] - o["fiber_length"]) / o["fiber_length"]
            worst["fiber_length"] = max(worst["fiber_length"], dl)
            if o["tendon_force"] >= 0.01 * f0:
                worst["fiber_length_loaded"] = max(worst["fiber_length_loaded"], dl)
            worst["tendon_force"] = max(worst["tendon_force"],
                                        abs(eq.tendon_force[k] - o["tendon_force"]) / f0)
            assert o["actuation"] == o["tendon_force"]
            worst["pennation_angle"] = max(worst["pennation_angle"],
                                           abs(eq.pennation_angle[k] - o["pennation_angle"]))
            worst["multipliers"] = max(
                worst["multipliers"],
                abs(eq.active_force_length[k] - o["active_force_length"]),
                abs(eq.passive_force[k] - o["passive_force"]))
    return worst


def test_reads_every_muscle(case):
    ms, name = case["muscles"], case["name"]
    kinds = {m.kind for m in ms.muscles}
    if name == "gait10dof18musc":
        assert len(ms.muscles) == 18 and kinds == {"Millard2012EquilibriumMuscle"}
        for m in ms.muscles:
            assert m.curve_parameters["active_minimum_value"] == 0.0
            assert m.fiber_damping == 0.1 and m.uses_fiber_damping
    else:
        assert len(ms.muscles) == 9 and kinds == {"Thelen2003Muscle"}
        for m in ms.muscles:
            assert m.curve_parameters == {"fmax_tendon_strain": 0.033,
                                          "fmax_muscle_strain": 0.6, "kshape_active": 0.5,
                                          "kshape_passive": 4.0, "af": 0.3, "flen": 1.8}
    assert ms.notes == []


@needs_opensim
def test_properties_match_opensim(case):
    for m, info in zip(case["muscles"].muscles, case["answer"]["muscles"], strict=True):
        assert (m.name, m.kind) == (info["name"], info["class"])
        assert m.minimum_fiber_length == pytest.approx(info["minimum_fiber_length"],
                                                       rel=1e-15, abs=1e-300)
        assert m.minimum_activation == info["minimum_activation"]
        if m.kind == "Millard2012EquilibriumMuscle":
            assert m.uses_fiber_damping == info["use_fiber_damping"]
            assert m.curves.active_minimum_value == info["active_minimum_value"]


@needs_opensim
def test_equilibrium_matches_opensim(case):
    w = _compare(case)
    print(f"{case['name']}: {w}")
    assert w["skipped"] == 0
    assert w["residual"] <= OPENSIM_TOLERANCE * (1 + 1e-6) + 1e-12
    assert w["tendon_force"] <= 2 * OPENSIM_TOLERANCE
    assert w["fiber_length_loaded"] <= 1e-7
    assert w["fiber_length"] <= 1e-4
    assert w["pennation_angle"] <= 1e-4
    assert w["multipliers"] <= 1e-6


@needs_opensim
def test_undamped_millard():
    c = _setup("gait10dof18musc", {"fiber_damping": 0.0})
    for m, info in zip(c["muscles"].muscles, c["answer"]["muscles"], strict=True):
        assert not m.uses_fiber_damping and not info["use_fiber_damping"]
        assert m.curves.active_minimum_value == info["active_minimum_value"] == 0.1
    w = _compare(c)
    print(f"undamped: {w}")
    assert w["skipped"] < len(c["answer"]["states"]) * len(c["muscles"].muscles)
    assert w["residual"] <= OPENSIM_TOLERANCE * (1 + 1e-6) + 1e-12
    assert w["tendon_force"] <= 2 * OPENSIM_TOLERANCE


@needs_opensim
def test_rigid_tendon_millard():
    c = _setup("gait10dof18musc", {"ignore_tendon_compliance": True})
    w = _compare(c)
    print(f"rigid: {w}")
    assert w["skipped"] == 0
    assert w["tendon_force"] <= 1e-12 and w["fiber_length"] <= 1e-12
    assert w["multipliers"] <= 1e-12


def test_strict_raises_without_equilibrium():
    m = read_osim_muscles(MODELS / "gait10dof18musc.osim").muscles[0]  # Millard: lM >= 0.4441 lM0
    short = m.tendon_slack_length + 0.3 * m.optimal_fiber_length  # tendon slack throughout
    eq = m.equilibrium(short, 0.5)
    assert bool(eq.at_minimum_fiber_length) and float(eq.tendon_force) == 0.0
    with pytest.raises(UsageError, match="no static equilibrium"):
        m.equilibrium(short, 0.5, strict=True)


def test_bad_files(tmp_path):
    text = (MODELS / "gait10dof18musc.osim").read_text()
    partial = text.replace("<FiberForceLengthCurve name=\"hamstrings_r_FiberForceLengthCurve\">",
                           "<FiberForceLengthCurve name=\"hamstrings_r_FiberForceLengthCurve\">"
                           "<stiffness_at_one_norm_force>3</stiffness_at_one_norm_force>", 1)
    assert partial != text
    (tmp_path / "partial.osim").write_text(partial)
    with pytest.raises(ModelFileError, match="all three or none"):
        read_osim_muscles(tmp_path / "partial.osim")
    other = text.replace('<Millard2012EquilibriumMuscle name="hamstrings_r">',
                         '<DeGrooteFregly2016Muscle name="hamstrings_r">', 1)
    other = other.replace("</Millard2012EquilibriumMuscle>", "</DeGrooteFregly2016Muscle>", 1)
    (tmp_path / "other.osim").write_text(other)
    with pytest.raises(ModelFileError, match="DeGrooteFregly2016Muscle"):
        read_osim_muscles(tmp_path / "other.osim")
