"""Oracle tests of the muscle paths: l_MT and moment arms r = −∂l_MT/∂q.

Oracles: assets/README.md §8b (JSON ``oracles.muscle_paths``: l_MT to 1e-9 m, moment arms to
1e-8 m at four postures) and the one-joint sweeps of §3.2 (JSON
``oracles.moment_arm_sweeps_cm_ours_vs_reference``, 'ours' column, printed to 0.01 cm). The
moment arms come from Pinocchio frame Jacobians; here they are also checked against central
finite differences of the lengths.
"""

from __future__ import annotations

import numpy as np
import pytest
from _oracles import model, reference

PATHS = reference()["oracles"]["muscle_paths"]
SWEEPS = reference()["oracles"]["moment_arm_sweeps_cm_ours_vs_reference"]
# clinical angle -> q: ankle dorsiflexion = q_ankle, knee flexion = −q_knee, hip flexion = q_hip
CLINICAL = {"ankle": (1, 1.0), "knee": (2, -1.0), "hip": (3, 1.0)}


def fd_moment_arms(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """−∂l_MT/∂q by central differences of Model.musculotendon_lengths (error ~1e-10 m)."""
    m = model()
    r = np.empty((m.n_muscles, m.nq))
    for j in range(m.nq):
        e = np.zeros(m.nq)
        e[j] = h
        r[:, j] = -(m.musculotendon_lengths(q + e) - m.musculotendon_lengths(q - e)) / (2 * h)
    return r


@pytest.mark.parametrize("case", PATHS, ids=[c["name"] for c in PATHS])
def test_lengths_and_moment_arms_oracle(case):
    m = model()
    q = np.array(case["q_rad"])
    l_mt = m.musculotendon_lengths(q)
    r = m.moment_arms(q)
    for i, name in enumerate(m.muscle_names):
        exp = case["muscles"][name]
        assert abs(l_mt[i] - exp["lMT"]) <= 1e-9, (name, l_mt[i], exp["lMT"])
        np.testing.assert_allclose(r[i], exp["r_mtp_ankle_knee_hip"], rtol=0, atol=1e-8,
                                   err_msg=name)
    # kinematics() returns the same lengths as lengths()
    np.testing.assert_allclose(m.paths.kinematics(q).length, l_mt, rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_moment_arms_equal_minus_length_gradient(seed):
    m = model()
    rng = np.random.default_rng(seed)
    q = rng.uniform([-0.05, -0.5, -1.9, -0.2], [0.5, 0.5, 0.0, 1.6])
    np.testing.assert_allclose(m.moment_arms(q), fd_moment_arms(q), rtol=0, atol=1e-8)


def test_no_muscle_spans_the_mtp_hinge():
    m = model()
    for case in PATHS:
        r = m.moment_arms(np.array(case["q_rad"]))
        assert np.all(np.abs(r[:, m.contact_index]) < 1e-15)  # round-off only


def test_lengthening_speed_is_minus_r_dot_qdot():
    """v_MT = dl_MT/dt = −r · q̇ (the Eq. 30 input), against a finite difference along q(t)."""
    m = model()
    q = np.array([0.05, 0.2, -0.6, 0.5])
    qd = np.array([0.3, -1.0, 2.0, -1.5])
    h = 1e-6
    v_fd = (m.musculotendon_lengths(q + h * qd) - m.musculotendon_lengths(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(-m.moment_arms(q) @ qd, v_fd, rtol=0, atol=1e-8)


SWEEP_CASES = [(mus, joint, row) for mus, by_joint in SWEEPS.items()
               for joint, rows in by_joint.items() for row in rows]


@pytest.mark.parametrize("muscle,joint,row", SWEEP_CASES,
                         ids=[f"{m}-{j}-{r[0]}" for m, j, r in SWEEP_CASES])
def test_one_joint_moment_arm_sweeps(muscle, joint, row):
    """§3.2: one joint swept, the others at 0; our moment arm in cm (our sign convention)."""
    m = model()
    angle_deg, ours_cm, _reference_cm = row
    j, sign = CLINICAL[joint]
    q = np.zeros(m.nq)
    q[j] = sign * np.deg2rad(angle_deg)
    r_cm = 100.0 * m.moment_arms(q)[m.muscle_names.index(muscle), j]
    assert abs(r_cm - ours_cm) <= 0.005 + 1e-9, (muscle, joint, angle_deg, r_cm, ours_cm)


def test_world_path_points():
    """World path points (for drawing) reproduce l_MT and sit on their links."""
    m = model()
    q = np.array(PATHS[2]["q_rad"])
    pts = m.path_points_world(q)
    l_mt = m.musculotendon_lengths(q)
    placements = m.skeleton.placements(q)
    for i, name in enumerate(m.muscle_names):
        p = pts[name]
        assert np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) == pytest.approx(l_mt[i],
                                                                                  abs=1e-15)
        for k, pp in enumerate(m.description.paths[i]):
            T = placements[pp.link]
            np.testing.assert_allclose(T[:3, :3] @ np.array(pp.xyz) + T[:3, 3], p[k],
                                       rtol=0, atol=1e-15)


def test_symbolic_paths_match():
    """The casadi twin's path Function gives the same l_MT and moment arms."""
    m = model()
    for case in PATHS:
        q = np.array(case["q_rad"])
        l_sym, r_sym = (np.asarray(v) for v in m.symbolic.path(q))
        np.testing.assert_allclose(l_sym.ravel(), m.musculotendon_lengths(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(r_sym, m.moment_arms(q), rtol=0, atol=1e-14)
