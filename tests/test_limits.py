"""Joint ranges (URDF <limit>), foot friction and passive limit moments (model TOML): read,
exposed by name, checked for bad input, and turned into the path-constraint rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _model_files import edit, line_of, load_error

import musclesim as ms
from musclesim.model.limits import FRICTION_MARGIN, RANGE_MARGIN, TOE_SLACK_BW

#: The sourced ranges of the shipped URDF (degrees, q convention; comments in the URDF).
RANGES_DEG = {"mtp": (-3.0, 80.0), "ankle": (-50.0, 40.0), "knee": (-140.0, 0.0),
              "hip": (0.0, 120.0)}



def test_ranges_by_name_in_both_conventions():
    model = ms.load_model()
    pm = model.skeleton.model  # Pinocchio reads the same <limit> values
    for i, j in enumerate(model.joint_names):
        r = model.joint_ranges[j]
        lo, up = RANGES_DEG[j]
        assert (r.lower, r.upper) == pytest.approx((math.radians(lo), math.radians(up)), abs=1e-6)
        assert (pm.lowerPositionLimit[i], pm.upperPositionLimit[i]) == (r.lower, r.upper)
    anat = model.anatomical_ranges()  # Fig. 3: hip = 180 - q_hip, knee = 180 + q_knee,
    theta1 = math.degrees(math.atan2(0.04468, 0.13220))  # ankle = 90 + theta1(0) - q_ankle
    assert np.degrees(anat["hip"]) == pytest.approx((60.0, 180.0), abs=1e-4)
    assert np.degrees(anat["knee"]) == pytest.approx((40.0, 180.0), abs=1e-4)
    assert np.degrees(anat["ankle"]) == pytest.approx((90 + theta1 - 40, 90 + theta1 + 50),
                                                      abs=1e-4)
    assert model.limits.friction == 0.8


def test_rows_have_known_values():
    model = ms.load_model()
    lim = model.limits
    q = np.array([0.0, 0.1, 0.05, -0.02])  # knee 0.05 rad hyperextended, hip 0.02 rad
    names = lim.row_names()
    rows = dict(zip(names, lim.rows(q, np.array([300.0, 400.0]), 800.0, margin=False),
                    strict=True))
    assert rows["knee: q <= upper"] == pytest.approx(0.05)
    assert rows["hip: q >= lower"] == pytest.approx(0.02)
    assert rows["ankle: q <= upper"] == pytest.approx(0.1 - math.radians(40), abs=1e-6)
    assert rows["friction: F_h <= mu F_v"] == pytest.approx(0.375 - 0.8 * 0.5)
    assert rows["friction: -F_h <= mu F_v"] == pytest.approx(-0.375 - 0.8 * 0.5)
    shrunk = dict(zip(names, lim.rows(q, np.array([300.0, 400.0]), 800.0), strict=True))
    assert shrunk["knee: q <= upper"] == pytest.approx(0.05 + RANGE_MARGIN)
    assert shrunk["friction: F_h <= mu F_v"] == pytest.approx(
        0.375 - 0.8 * (1 - FRICTION_MARGIN) * 0.5)
    # the toe carries F_v less the heel's force: a heel force of 500 N over F_v = 400 N is a
    # toe pulling 100 N, i.e. a violated row of 100/800 BW
    names = lim.row_names(toe=True)
    grf = np.array([300.0, 400.0])
    plain = dict(zip(names, lim.rows(q, grf, 800.0, heel=500.0, margin=False), strict=True))
    assert plain["toe: F_v - heel force >= 0"] == pytest.approx(0.125)
    slack = dict(zip(names, lim.rows(q, grf, 800.0, heel=500.0), strict=True))
    assert slack["toe: F_v - heel force >= 0"] == pytest.approx(0.125 - TOE_SLACK_BW)


def test_lower_not_below_upper_is_named(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    edit(urdf, '<limit lower="-2.443461" upper="0.000000"', '<limit lower="0.5" upper="0.2"')
    err = load_error(assets)
    assert err.file == str(urdf) and err.row == line_of(urdf, 'lower="0.5"')
    assert err.field == "joint knee: limit.lower"
    assert "not below upper" in str(err) and "lower < upper" in str(err)


def test_missing_and_non_numeric_limits_are_named(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    edit(urdf, '<limit lower="0.000000" upper="2.094395"', '<limit lower="zero" upper="2.094395"')
    err = load_error(assets)
    assert err.field == "joint hip: limit.lower" and "'zero' is not a number" in str(err)
    edit(urdf, '<limit lower="zero" upper="2.094395" effort="10000" velocity="100"/>', "")
    err = load_error(assets)
    assert "revolute joint 'hip' has no <limit>" in str(err) and err.row is not None


def test_standing_posture_outside_its_range_is_named(assets):
    toml = assets / "jumper.toml"
    edit(toml, "knee_flexion_deg = 19.0", "knee_flexion_deg = 150.0")
    err = load_error(assets)
    assert err.file == str(toml) and err.field == "standing.knee_flexion_deg"
    assert err.row == line_of(toml, "knee_flexion_deg")
    assert "outside joint 'knee'" in str(err) and "valid: 0 to 140 deg" in str(err)


def test_bad_friction_and_passive_tables_are_named(assets):
    toml = assets / "jumper.toml"
    ground = "friction_coefficient = 0.8\n\n[passive"  # [seat] has a key of the same name
    edit(toml, ground, ground.replace("0.8", "-0.1"))
    err = load_error(assets)
    assert err.field == "ground.friction_coefficient" and "-0.1 is outside" in str(err)
    edit(toml, ground.replace("0.8", "-0.1"), ground)
    edit(toml, "knee = { k = [", "kne = { k = [")
    err = load_error(assets)
    assert err.field == "passive_joint_moments.kne" and "did you mean 'knee'" in str(err)


def test_passive_moments_follow_their_law_in_both_twins(assets):
    """Anderson & Pandy (1999): tau = k1 exp(k2 (q - th2)) + k3 exp(k4 (q - th1)) per leg."""
    edit(assets / "jumper.toml", 'enabled = false\nsource = "Anderson',
         'enabled = true\nsource = "Anderson')
    model = ms.load_model(assets / "jumper.toml")
    q = np.array([0.02, 0.6, -2.2, 1.95])
    tau = model.passive_torque(q)
    k1, k2, k3, k4 = -6.09, 33.94, 11.03, -11.33  # knee, from the TOML (Falisse et al. 2019)
    knee = k1 * math.exp(k2 * (q[2] - 0.13)) + k3 * math.exp(k4 * (q[2] + 2.4))
    assert tau[2] == pytest.approx(2 * knee, rel=1e-12)  # two legs lumped
    assert tau[3] < -5.0 and tau[1] < -50.0  # the hip and ankle pushed back from their ends
    x = model.standing_state()  # the standing procedure holds the passive moments too
    assert np.max(np.abs(model.accelerations(x))) < 1e-8
    x[:4] = q
    u = np.full(model.nu, 0.3)
    f_np = model.rhs(0.0, x, u)
    f_ca = np.asarray(model.symbolic.rhs(x, u)).ravel()
    assert np.max(np.abs(f_ca - f_np) / (1.0 + np.abs(f_np))) < 1e-9
    off = ms.load_model()
    assert np.all(off.passive_torque(q) == 0.0)
