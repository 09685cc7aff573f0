"""The task-neutral outputs a seated task writes: the signals figure and the replay's seat.
Oracles: the figure's force panel carries the seat's curve only when the model has a seat, and
the seat board's top in the replay scene is the seat surface of the model file."""

from __future__ import annotations

import numpy as np
import pytest

import musclesim as ms
from musclesim.results.figures import fig_signals
from musclesim.results.replay import build_replay
from musclesim.trajectory import Trajectory


def _held(model, x, n: int = 11) -> Trajectory:
    t = np.linspace(0.0, 0.5, n)
    X = np.repeat(np.asarray(x, float)[None, :], n, axis=0)
    return Trajectory(t, X, X[:, model.slices["activation"]], model.state_names,
                      model.control_names)


@pytest.fixture(scope="module")
def seated():
    m = ms.load_model().with_seat()
    return m, _held(m, m.seated_state())


def test_signals_figure_of_a_seated_motion(seated, tmp_path):
    m, traj = seated
    path = fig_signals(m, traj, tmp_path / "s.png", title="sitting still")
    assert path.stat().st_size > 20_000
    with pytest.raises(ValueError, match="states"):
        fig_signals(m, Trajectory(traj.t, traj.x[:, :4], None, m.state_names[:4], ()),
                    tmp_path / "bad.png")


def test_replay_draws_the_seat_at_its_height(seated):
    m, traj = seated
    rep = build_replay(m, traj)
    boards = [c for c in rep.static if getattr(c, "path", None) is not None
              and c.path.lower().endswith("/seat") and type(c).__name__ == "SetTransform"]
    assert len(boards) == 1
    z = np.asarray(boards[0].matrix, float).reshape(4, 4)[2, 3]
    assert z + 0.02 == pytest.approx(m.seat.height, abs=1e-12)  # a 4 cm board, top = seat
    plain = build_replay(ms.load_model(), _held(ms.load_model(), ms.load_model().standing_state()))
    assert not any(c.path.lower().endswith("/seat") for c in plain.static)


def test_replay_draws_the_seat_force_at_its_centre_of_pressure(seated):
    """Sitting still, the seat's arrow carries the seat's resultant (the ground's and the
    seat's vertical forces hold the body weight: static equilibrium), acts between the seat's
    contact points, and is as long as the ground's per body weight; no arrow without a seat."""
    from musclesim.results.replay import GRF_HEAD, GRF_M_PER_BODY_WEIGHT

    m, traj = seated
    rep = build_replay(m, traj)
    f = rep.frames
    np.testing.assert_allclose(f.seat[0], m.seat_reaction(traj.x[0]), rtol=1e-12)
    assert f.seat[0, 1] + f.grf[0, 1] == pytest.approx(m.body_weight, rel=1e-3)
    pts = m.skeleton.point_positions(traj.x[0, :m.nq], m.seat_points)
    assert pts[:, 0].min() - 1e-9 <= f.seat_at[0, 0] <= pts[:, 0].max() + 1e-9
    clips = rep.animation().clips
    shaft = clips["/musclesim/seat_force/shaft/<object>"].tracks
    length = np.asarray(shaft["scale"].values)[0][1] + GRF_HEAD[0]
    assert length == pytest.approx(GRF_M_PER_BODY_WEIGHT * np.linalg.norm(f.seat[0])
                                   / m.body_weight, rel=1e-5)
    plain = build_replay(ms.load_model(), _held(ms.load_model(), ms.load_model().standing_state()))
    assert plain.frames.seat is None and "/musclesim/seat_force" not in plain.animation().clips


def test_a_results_folder_gives_back_its_model_variant(tmp_path):
    """summary.json's ``model`` block (seat on, wrap surfaces) switches them on again for the
    replay; a folder without it, or with a summary that does not read, leaves the model as
    loaded."""
    import json

    from musclesim.results.study import recorded_model

    plain = ms.load_model()
    assert recorded_model(plain, tmp_path) is plain
    (tmp_path / "summary.json").write_text("{ not json")
    assert recorded_model(plain, tmp_path) is plain
    (tmp_path / "summary.json").write_text(json.dumps({"model": {"seat": True,
                                                                 "wrap_surfaces": 1}}))
    (tmp_path / "trajectories.csv").write_text("")
    m = recorded_model(plain, tmp_path / "trajectories.csv")  # a file: its folder is read
    assert m.seat is not None and len(m.description.wraps) == 1
    assert plain.seat is None and not plain.description.wraps
