"""The stick-figure filmstrip (``fig_stick_figures.png``): its geometry against hand-computed
planar kinematics of the shipped URDF, the instants it draws, the PNG, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.results.analysis import contact_phase
from musclesim.results.stick import (
    STICK_POINTS,
    fig_stick_figures,
    head_geometry,
    stick_instants,
    stick_points,
)
from musclesim.tasks.cmj.plots import FIGURES, write_figures
from musclesim.trajectory import Trajectory

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# joint origins of assets/urdf/jumper.urdf, (x, z) in the parent link frame (m)
ANKLE_IN_FOOT = np.array([-0.13220, 0.04468])
KNEE_IN_SHANK = np.array([-0.00527, 0.42296])
HIP_IN_THIGH = np.array([0.01089, 0.41553])
HEEL_IN_FOOT = np.array([-0.18178, 0.0])   # heel_spring.heel_point_m of the shipped model
HEAD_IN_HAT = np.array([0.0, 0.64])        # the URDF's hat_head sphere (radius 0.1)


def _rot_y(theta: float) -> np.ndarray:
    """(x, z) block of a rotation by theta about +y: x' = x cos + z sin, z' = -x sin + z cos."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, s], [-s, c]])


def _hand_fk(q) -> dict[str, np.ndarray]:
    """Planar forward kinematics of the serial chain mtp → ankle → knee → hip, by hand."""
    R_foot = _rot_y(q[0])
    ankle = R_foot @ ANKLE_IN_FOOT
    R_shank = R_foot @ _rot_y(q[1])
    knee = ankle + R_shank @ KNEE_IN_SHANK
    R_thigh = R_shank @ _rot_y(q[2])
    hip = knee + R_thigh @ HIP_IN_THIGH
    R_hat = R_thigh @ _rot_y(q[3])
    return {"toe": np.zeros(2), "heel": R_foot @ HEEL_IN_FOOT, "ankle": ankle, "knee": knee,
            "hip": hip, "head": hip + R_hat @ HEAD_IN_HAT}


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


def _squat(model, n_samples: int = 21, tf: float = 0.6, **kw) -> Trajectory:
    """Standing, down to ankle +25°, knee −90°, hip +70° and back up (a synthetic motion)."""
    x0 = model.standing_state()
    t = np.linspace(0.0, tf, n_samples)
    s = 0.5 - 0.5 * np.cos(2.0 * np.pi * t / tf)
    X = np.tile(x0, (n_samples, 1))
    X[:, model.slices["q"]] = x0[model.slices["q"]] + s[:, None] * np.radians([0, 25, -90, 70])
    U = np.zeros((n_samples, model.nu))
    return Trajectory(t, X, U, model.state_names, model.control_names, **kw)


# --- geometry ---------------------------------------------------------------------------------
def test_points_at_zero_are_the_urdf_joint_origins(model):
    p = stick_points(model, np.zeros(model.nq))
    assert set(p) == set(STICK_POINTS)
    np.testing.assert_allclose(p["toe"], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p["heel"], [-0.18178, 0.0], atol=1e-12)
    np.testing.assert_allclose(p["ankle"], [-0.13220, 0.04468], atol=1e-12)
    np.testing.assert_allclose(p["knee"], p["ankle"] + [-0.00527, 0.42296], atol=1e-12)
    np.testing.assert_allclose(p["hip"], p["knee"] + [0.01089, 0.41553], atol=1e-12)
    np.testing.assert_allclose(p["head"], p["hip"] + [0.0, 0.64], atol=1e-12)
    assert head_geometry(model) == pytest.approx((0.64, 0.10))


# joint angles inside the URDF limits (mtp -3..80°, ankle -50..40°, knee -140..0°, hip 0..120°)
@pytest.mark.parametrize("q", [np.radians([10.0, 25.0, -90.0, 70.0]),
                               np.radians([40.0, -30.0, -120.0, 100.0]),
                               np.array([0.3, -0.4, -0.5, 0.6])])
def test_rotated_points_match_hand_kinematics(model, q):
    p = stick_points(model, q)
    ref = _hand_fk(q)
    for name in STICK_POINTS:
        np.testing.assert_allclose(p[name], ref[name], atol=1e-12, err_msg=name)
    # rigid segments: lengths as at q = 0, the toe hinge fixed at the origin
    z = stick_points(model, np.zeros(model.nq))
    np.testing.assert_allclose(p["toe"], [0.0, 0.0], atol=1e-12)
    for a, b in (("toe", "heel"), ("toe", "ankle"), ("heel", "ankle"), ("ankle", "knee"),
                 ("knee", "hip"), ("hip", "head")):
        assert np.linalg.norm(p[a] - p[b]) == pytest.approx(np.linalg.norm(z[a] - z[b]),
                                                            abs=1e-12), (a, b)
    # plantarflexing the foot (q0 > 0 here) lifts the heel off the ground
    if q[0] > 0:
        assert p["heel"][1] > 0.0


def test_standing_posture_is_upright(model):
    q = model.standing_state()[model.slices["q"]]
    p = stick_points(model, q)
    heights = [p[k][1] for k in ("ankle", "knee", "hip", "head")]
    assert heights == sorted(heights) and 1.4 < p["head"][1] < 1.7
    assert abs(p["heel"][1]) < 0.01  # heel on the ground when standing


def test_stick_points_rejects_a_wrong_q(model):
    with pytest.raises(ValueError, match=r"q must have shape \(4,\)"):
        stick_points(model, np.zeros(3))


# --- instants ---------------------------------------------------------------------------------
def test_instants_are_even_and_include_standing_and_liftoff(model):
    tr = _squat(model, n_samples=21, tf=0.6)
    times = stick_instants(tr, 10)
    assert len(times) == 10 and times[0] == 0.0 and times[-1] == tr.t[-1]
    np.testing.assert_allclose(np.diff(times), 0.6 / 9, rtol=1e-12)
    # a trajectory running past its lift-off event is cut there first
    cut = _squat(model, n_samples=21, tf=0.6, events={"liftoff": 0.45})
    assert stick_instants(contact_phase(cut), 4)[-1] == pytest.approx(0.45)


# --- the PNG ----------------------------------------------------------------------------------
def test_png_is_a_readable_strip(model, tmp_path):
    import matplotlib.image as mpimg

    out = fig_stick_figures(model, _squat(model), tmp_path / "sub" / "strip.png", label="squat")
    assert out == tmp_path / "sub" / "strip.png"
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(out)
    h, w = img.shape[:2]
    assert w > 2 * h, (w, h)              # a filmstrip
    assert h > 300 and w > 500            # what tests/test_cmj_outputs.py asks of FIGURES
    assert img[..., :3].std() > 0.05      # not blank
    # fewer instants: a narrower strip
    small = mpimg.imread(fig_stick_figures(model, _squat(model), tmp_path / "n3.png", n=3))
    assert small.shape[1] < w


def test_write_figures_writes_the_strip(model, tmp_path):
    assert FIGURES[-1] == "fig_stick_figures.png" and len(FIGURES) == 5
    paths = write_figures(model, _squat(model, n_samples=11), tmp_path, label="squat")
    assert set(paths) == {name.removesuffix(".png") for name in FIGURES}
    assert paths["fig_stick_figures"] == tmp_path / "fig_stick_figures.png"
    for name in FIGURES:
        assert (tmp_path / name).read_bytes()[:8] == PNG_SIGNATURE, name


# --- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 0, -3, 2.5, True])
def test_bad_n(model, tmp_path, n):
    with pytest.raises(ValueError, match=r"n must be an integer >= 2"):
        fig_stick_figures(model, _squat(model), tmp_path / "x.png", n=n)
    assert not (tmp_path / "x.png").exists()


def test_empty_trajectory(model, tmp_path):
    empty = Trajectory(np.zeros(0), np.zeros((0, model.nx)), np.zeros((0, model.nu)),
                       model.state_names, model.control_names)
    with pytest.raises(ValueError, match=r"traj must hold at least one sample"):
        fig_stick_figures(model, empty, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
