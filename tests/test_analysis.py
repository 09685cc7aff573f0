"""The generic trajectory analysis (musclesim.results.analysis): the peaks a movement study
reports, against statics. Oracles: held still, the muscles' net joint moments balance gravity
(tau = g(q) at every joint the muscles cross), the ground and seat forces hold the body weight,
and the trunk's lean is the HAT frame's angle from vertical."""

from __future__ import annotations

import math

import numpy as np
import pytest

import musclesim as ms
from musclesim.results.analysis import movement_peaks, role_links
from musclesim.trajectory import Trajectory


def _held(model, x, n: int = 5) -> Trajectory:
    X = np.repeat(np.asarray(x, float)[None, :], n, axis=0)
    return Trajectory(np.linspace(0.0, 0.4, n), X, X[:, model.slices["activation"]],
                      model.state_names, model.control_names)


def test_peaks_of_quiet_standing_are_the_gravity_moments():
    m = ms.load_model()
    x = m.standing_state()
    p = movement_peaks(m, _held(m, x))
    g = m.gravity(x[:m.nq]) / m.legs / m.total_mass  # N m/kg per leg, q's signs
    j = m.joint_index
    assert p["peak_knee_extensor_moment_Nm_per_kg"] == pytest.approx(g[j["knee"]], abs=1e-9)
    assert p["peak_hip_extensor_moment_Nm_per_kg"] == pytest.approx(-g[j["hip"]], abs=1e-9)
    assert p["peak_ankle_plantarflexor_moment_Nm_per_kg"] == pytest.approx(-g[j["ankle"]],
                                                                          abs=1e-9)
    assert p["peak_ankle_plantarflexor_moment_Nm_per_kg"] > 0  # standing leans on the toes
    assert p["peak_vertical_grf_bw"] == pytest.approx(1.0, abs=1e-6)
    assert "peak_seat_force_bw" not in p and p["movement_time_s"] == pytest.approx(0.4)
    R = m.skeleton.placements(x[:m.nq])[role_links(m)["hip"]][:3, :3]
    assert p["peak_trunk_lean_deg"] == pytest.approx(math.degrees(math.atan2(R[0, 2], R[2, 2])))


def test_sitting_still_the_seat_and_ground_hold_the_body_weight():
    m = ms.load_model().with_seat()
    p = movement_peaks(m, _held(m, m.seated_state()))
    assert p["peak_vertical_grf_bw"] + p["peak_seat_force_bw"] == pytest.approx(1.0, abs=1e-3)
    assert p["peak_seat_force_bw"] > 0.5
