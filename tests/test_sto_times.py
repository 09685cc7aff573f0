"""Times in the OpenSim tables musclesim writes: strictly increasing, more than
``TIME_TOLERANCE`` (1e-6 s) apart, the event sample kept (``musclesim.results.io.distinct_times``).

Oracles: the times and values of each file against the trajectory written (a lift-off sample
1e-9 s after a grid point, as the simulators append it), and OpenSim's own inverse dynamics
(4.6, child process): on the motion file musclesim writes it prints distinct times, while on
the same samples written as they are it prints one time twice (8 decimals), the defect the rule
removes.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import musclesim as ms
from musclesim.exchange import export_osim, write_motion, write_states
from musclesim.exchange.moco import write_moco_trajectory
from musclesim.results import io
from musclesim.results.io import TIME_TOLERANCE, distinct_times
from musclesim.trajectory import Trajectory

GAP = 1.3e-9  # s: the lift-off sample after its grid point (issue 20)


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


def near_duplicate_trajectory(model, n: int = 31, dt: float = 0.01) -> Trajectory:
    """Smooth motion from standing on a 10 ms grid, with a lift-off sample GAP after the last
    grid point whose values differ from the grid point's (as an interpolated event's do)."""
    x0 = model.standing_state()
    t = np.arange(n) * dt
    x = np.tile(x0, (n, 1))
    x[:, 1:4] += 0.2 * np.sin(3.0 * t)[:, None] * np.array([1.0, -1.0, 1.0])
    x[:, 5:8] = 0.6 * np.cos(3.0 * t)[:, None] * np.array([1.0, -1.0, 1.0])
    u = np.full((n, model.nu), 0.3)
    t_lo = t[-1] + GAP
    x_lo = x[-1] + 1e-3  # distinguishable from the grid point's values
    t, x, u = np.append(t, t_lo), np.vstack([x, x_lo]), np.vstack([u, np.full(model.nu, 0.4)])
    return Trajectory(t, x, u, model.state_names, model.control_names, events={"liftoff": t_lo})


def table(path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln == "endheader")
    return lines[end + 1].split("\t"), np.array([[float(v) for v in ln.split("\t")]
                                                for ln in lines[end + 2:]])


# --- the rule ----------------------------------------------------------------------------------
def test_rule_keeps_the_event_sample_and_drops_its_neighbour():
    t = np.array([0.0, 0.01, 0.02, 0.02 + GAP])
    assert distinct_times(t, {"liftoff": 0.02 + GAP}).tolist() == [0, 1, 3]
    assert distinct_times(t).tolist() == [0, 1, 3]  # the last sample is kept too


def test_rule_drops_repeats_and_keeps_the_first_of_a_close_pair():
    t = np.array([0.0, 0.0, 0.005, 0.005 + 5e-7, 0.004, 0.01])
    assert distinct_times(t).tolist() == [0, 2, 5]
    # an event inside the run: its sample replaces the one 5e-7 s before it
    assert distinct_times(t, {"mid": 0.005 + 5e-7}).tolist() == [0, 3, 5]
    # an event time no sample is near pins nothing
    assert distinct_times(t, {"far": 0.0071}).tolist() == [0, 2, 5]


def test_rule_leaves_a_regular_grid_alone():
    t = np.linspace(0.0, 1.0, 1001)
    assert np.array_equal(distinct_times(t), np.arange(1001))
    assert distinct_times([]).tolist() == []


def test_rule_rejects_a_bad_tolerance():
    with pytest.raises(ValueError, match="tolerance"):
        distinct_times([0.0, 1.0], tol=-1.0)


# --- every writer of OpenSim tables ------------------------------------------------------------
def check_times(t_file: np.ndarray, traj: Trajectory) -> None:
    assert np.all(np.diff(t_file) > TIME_TOLERANCE)
    assert len(t_file) == len(traj.t) - 1
    assert t_file[-1] == traj.t[-1] == traj.events["liftoff"]


def test_write_sto_keeps_the_event_sample(model, tmp_path):
    traj = near_duplicate_trajectory(model)
    path = io.write_sto(traj, tmp_path / "trajectories.sto")
    labels, rows = table(path)
    check_times(rows[:, 0], traj)
    last = dict(zip(labels, rows[-1], strict=True))
    assert last["activation/VAS"] == traj["activation/VAS"][-1]  # the event's values
    assert last["q/knee"] == pytest.approx(np.degrees(traj["q/knee"][-1]), rel=1e-15)
    back = io.read_sto(path, model)
    np.testing.assert_allclose(back.x[-1], traj.x[-1], rtol=1e-14, atol=1e-14)
    assert back.events == traj.events


def test_osim_files_and_moco_file_keep_the_event_sample(model, tmp_path):
    traj = near_duplicate_trajectory(model)
    for path in (write_motion(model, traj, tmp_path / "q.mot"),
                 write_states(model, traj, tmp_path / "states.sto"),
                 write_moco_trajectory(model, traj, tmp_path / "moco.sto")):
        labels, rows = table(path)
        check_times(rows[:, 0], traj)
        col = labels.index("knee" if path.suffix == ".mot" else "/jointset/knee/knee/value")
        value = np.degrees(traj["q/knee"][-1]) if path.suffix == ".mot" else traj["q/knee"][-1]
        assert rows[-1, col] == value


def test_csv_keeps_every_sample(model, tmp_path):
    traj = near_duplicate_trajectory(model)
    assert len(io.read_csv(io.write_csv(traj, tmp_path / "t.csv")).t) == len(traj.t)


# --- OpenSim's inverse dynamics ------------------------------------------------------------------
@pytest.mark.skipif(importlib.util.find_spec("opensim") is None,
                    reason="needs the opensim package (pip install -e '.[opensim]')")
def test_opensim_inverse_dynamics_prints_distinct_times(model, tmp_path):
    from musclesim.exchange.opensim_oracle import opensim_evaluate

    traj = near_duplicate_trajectory(model)
    osim = export_osim(model, tmp_path / "jumper.osim")
    ours = write_motion(model, traj, tmp_path / "ours.mot")
    raw = tmp_path / "raw.mot"  # every sample as it is: what the rule prevents
    text = ours.read_text().splitlines()
    end = text.index("endheader")
    rows = ["\t".join(repr(float(v)) for v in (t, *np.degrees(q)))
            for t, q in zip(traj.t, traj.x[:, :4], strict=True)]
    raw.write_text("\n".join([*(ln.replace(f"nRows={len(traj.t) - 1}", f"nRows={len(rows)}")
                                for ln in text[:end + 2]), *rows]) + "\n")
    got = {}
    for name, path in (("ours", ours), ("raw", raw)):
        answer = opensim_evaluate({"model": str(osim), "inverse_dynamics": {
            "coordinates": str(path), "output": str(tmp_path / f"{name}_id.sto")}})
        got[name] = answer["inverse_dynamics"]
    ours_t = got["ours"]["printed_times"]
    assert got["ours"]["ok"] and len(ours_t) == len(traj.t) - 1
    assert len(set(ours_t)) == len(ours_t)
    assert np.all(np.diff([float(v) for v in ours_t]) > 0)
    raw_t = got["raw"]["printed_times"]
    assert len(raw_t) == len(traj.t) and raw_t[-1] == raw_t[-2]  # the defect, in OpenSim
