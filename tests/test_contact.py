"""Oracle tests of the heel spring (assets/README.md §6, default-model.json ``heel_spring`` and
``oracles.heel_spring_law``)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclesim.model.backend import CA
from musclesim.model.contact import HeelSpring

REFERENCE = Path(os.environ.get("MUSCLESIM_REFERENCE", "/work/shared/reference"))

# default-model.json heel_spring (the model file's values, copied)
K, C = 20000.0, 260.0
# oracles.heel_spring_law: (q_mtp [rad], qd_mtp [rad/s], tau [N m])
LAW = [
    (-0.001, 0.0, 20.0),
    (-0.001, 0.1, 0.0),
    (-0.001, -0.1, 46.0),
    (0.01, -0.5, 0.0),
    (-0.005, 0.2, 48.0),
]
I_EFF_STANDING, ZETA_STANDING, EIG_STANDING = 0.86008, 0.991, (-151.1 + 20.2j, -151.1 - 20.2j)
I_EFF_WORST, ZETA_WORST = 0.1388, 2.47
STATIC_TORQUE_STANDING, DEFLECTION_STANDING_DEG = 55.6145, 0.1593
TORQUE_WEIGHT_OVER_HEEL, DEFLECTION_WEIGHT_OVER_HEEL_DEG = 139.094, 0.3985


@pytest.fixture(scope="module")
def heel() -> HeelSpring:
    return HeelSpring(stiffness=K, damping=C)


def test_heel_spring_law_table(heel):
    q, qd, tau = (np.array(col) for col in zip(*LAW, strict=True))
    assert np.allclose(heel.torque(q, qd), tau, rtol=0, atol=1e-9)
    for qi, qdi, ti in LAW:
        assert float(heel.torque(qi, qdi)) == pytest.approx(ti, abs=1e-9)


def test_heel_spring_is_one_sided(heel):
    # heel on or above the ground carries nothing, whatever the velocity
    for qd in (-10.0, 0.0, 10.0):
        assert heel.torque(0.0, qd) == 0.0
        assert heel.torque(0.02, qd) == 0.0
    # never pulls the heel down
    q = np.linspace(-0.01, 0.01, 21)[:, None]
    qd = np.linspace(-1.0, 1.0, 21)[None, :]
    assert np.all(heel.torque(q, qd) >= 0.0)
    # pure spring below the ground at rest
    assert heel.torque(-0.002, 0.0) == pytest.approx(40.0, rel=1e-14)


def test_standing_deflections(heel):
    q = heel.static_deflection(STATIC_TORQUE_STANDING)
    assert math.degrees(-q) == pytest.approx(DEFLECTION_STANDING_DEG, abs=5e-5)
    assert heel.torque(q, 0.0) == pytest.approx(STATIC_TORQUE_STANDING, rel=1e-12)
    q_w = heel.static_deflection(TORQUE_WEIGHT_OVER_HEEL)
    assert math.degrees(-q_w) == pytest.approx(DEFLECTION_WEIGHT_OVER_HEEL_DEG, abs=5e-5)
    assert math.degrees(-q_w) <= 0.5  # §6: deflection under body weight over the heel <= 0.5 deg


def test_heel_mode(heel):
    eig = heel.eigenvalues(I_EFF_STANDING)
    assert eig[0] == pytest.approx(EIG_STANDING[0], abs=0.05)
    assert eig[1] == pytest.approx(EIG_STANDING[1], abs=0.05)
    assert np.allclose(I_EFF_STANDING * eig**2 + C * eig + K, 0.0, atol=1e-8)
    assert heel.damping_ratio(I_EFF_STANDING) == pytest.approx(ZETA_STANDING, abs=5e-4)
    assert heel.damping_ratio(I_EFF_WORST) == pytest.approx(ZETA_WORST, abs=5e-3)
    # overdamped there: two real roots, the faster one first
    worst = heel.eigenvalues(I_EFF_WORST)
    assert np.all(worst.imag == 0.0) and worst[0].real < worst[1].real < 0.0
    with pytest.raises(ValueError):
        heel.eigenvalues(0.0)


def test_casadi_backend_matches_numpy(heel):
    q_s, qd_s = ca.SX.sym("q", len(LAW), 1), ca.SX.sym("qd", len(LAW), 1)
    fn = ca.Function("heel", [q_s, qd_s], [heel.torque(q_s, qd_s, xp=CA)])
    q, qd, _ = (np.array(col) for col in zip(*LAW, strict=True))
    assert np.allclose(np.array(fn(q, qd)).ravel(), heel.torque(q, qd), rtol=1e-12, atol=1e-12)


def test_validation_and_no_silent_defaults(heel):
    with pytest.raises(TypeError):
        HeelSpring()  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="stiffness"):
        HeelSpring(stiffness=0.0, damping=C)
    with pytest.raises(ValueError, match="damping"):
        HeelSpring(stiffness=K, damping=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        heel.stiffness = 1.0  # type: ignore[misc]


def test_embedded_oracles_match_reference_json():
    path = REFERENCE / "default-model.json"
    if not path.exists():
        pytest.skip(f"reference data set not available at {path}")
    ref = json.loads(path.read_text())
    hs = ref["heel_spring"]
    assert (hs["k"], hs["c"]) == (K, C)
    assert [(r["q_mtp"], r["qd_mtp"], r["tau"]) for r in ref["oracles"]["heel_spring_law"]] == LAW
    assert (hs["I_eff_standing"], hs["zeta_standing"]) == (I_EFF_STANDING, ZETA_STANDING)
    assert tuple(complex(s.strip("()")) for s in hs["eig_standing"]) == EIG_STANDING
    assert (hs["I_eff_worst"], hs["zeta_worst"]) == (I_EFF_WORST, ZETA_WORST)
    assert (hs["static_torque_standing"], hs["deflection_standing_deg"]) == (
        STATIC_TORQUE_STANDING,
        DEFLECTION_STANDING_DEG,
    )
    assert (hs["torque_weight_over_heel"], hs["deflection_weight_over_heel_deg"]) == (
        TORQUE_WEIGHT_OVER_HEEL,
        DEFLECTION_WEIGHT_OVER_HEEL_DEG,
    )
