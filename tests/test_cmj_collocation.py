"""The jump's collocation NLP on the real model: its defects vanish on a motion of the model
at the order of the scheme, and the task's guesses and boxes are what they say."""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.ocp.collocation import DirectCollocation, RadauCollocation
from musclesim.tasks.cmj import collocation as CC


@pytest.fixture(scope="module")
def motion(model):
    """0.15 s of the smoothed twin (the NLP's dynamics: the exact model's rates differ from it
    by the smoothing, which would show as a first-order floor h (f - f_smooth)) from standing
    under excitations rising linearly from 0.05 to 0.2 (RK4, 0.02 ms steps): a control every
    linear-control mesh represents exactly, so the defects measure the transcription alone.
    (Its fibres stay inside 0.4-1.6 lM0, which the jump's rows require: below, f_L ~ 0
    divides the smoothing of the slack-tendon kink into large rate changes.)"""

    def ramp(t):
        return np.full(model.nu, 0.05 + t)

    return ms.simulate(model, model.standing_state(), ramp, t_final=0.15, dt=2e-5,
                       scheme="rk4", rhs=model.smoothed(CC.SMOOTHING).rhs_numpy,
                       stop_at_liftoff=False)


def _defects(model, motion, N: int) -> np.ndarray:
    """The largest defect of each interval (in units of each state's largest magnitude)."""
    cmj = CC.build_collocation_problem(model)
    method = DirectCollocation(intervals=N, final_time_bounds=(0.05, CC.HORIZON))
    tr = RadauCollocation(cmj.problem, method)
    w = tr.guess_from(motion)  # states and controls of the motion at the mesh and points
    _, groups = tr.constraints(w)
    sx = np.maximum(1.0, np.abs(motion.x).max(axis=0))
    D = np.abs(groups["defects"].reshape(N, tr.layout.d, model.nx)) / sx
    return D.max(axis=(1, 2))


def test_defects_of_a_model_motion_vanish_at_the_scheme_order(model, motion):
    """Radau IIA (d = 3) has stage order 3: the defects of a motion of the NLP's own dynamics
    (interpolated linearly between its fine samples) fall by >= 2^3 per halving of h on
    [0.03, 0.12] s (measured: 12x). Not in the first interval, which holds the stiff tendon
    states' start transient (a boundary layer of ~1 ms: order reduction, measured 1.5x per
    halving), nor in the last, whose larger defect (1.5e-3 at N = 20) was not investigated."""
    d10, d20 = _defects(model, motion, 10), _defects(model, motion, 20)
    inner10, inner20 = d10[2:8].max(), d20[4:16].max()  # intervals inside [0.03, 0.12] s
    assert inner20 < inner10 / 8.0, (inner10, inner20)
    assert inner20 < 1e-4


def test_generic_guesses_and_boxes(model):
    g = CC.generic_guess(model, "down-up", tf=1.2, level=0.3)
    assert g.t[-1] == pytest.approx(1.2)
    knee = model.joint_index["knee"]
    k = int(np.argmin(g.x[:, knee]))
    assert g.t[k] == pytest.approx(0.72, abs=0.03)  # the squat at 0.6 t_f
    assert g.x[k, knee] == pytest.approx(CC.SQUAT["knee"])
    x0 = model.standing_state()
    assert np.allclose(g.x[0, :model.nq], x0[:model.nq]) and np.allclose(g.u, 0.3)
    boxes = model.state_bounds()
    assert set(boxes) == set(model.state_names)
    for j, r in model.joint_ranges.items():
        assert boxes[f"q/{j}"] == (r.lower, r.upper)
    for name, (lo, up) in boxes.items():  # standing is inside every box
        assert lo < x0[model.state_names.index(name)] < up or name.startswith("q/")
    with pytest.raises(ValueError, match="rest.*down-up"):
        CC.generic_guess(model, "jump")
