"""Trajectory files: CSV and OpenSim .sto round trips, the .sto header, JSON, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import musclesim as ms
from musclesim.errors import ModelFileError
from musclesim.results import io
from musclesim.trajectory import Trajectory


@pytest.fixture(scope="module")
def model() -> ms.Model:
    return ms.load_model()


@pytest.fixture(scope="module")
def traj(model) -> Trajectory:
    """A short real simulation, with an extra signal and an event."""
    tr = ms.simulate(model, model.standing_state(), 0.4, t_final=0.01)
    grf = np.array([model.ground_reaction(x)[1] for x in tr.x])
    tr = tr.with_extra(**{"grf/vertical": grf})
    return Trajectory(tr.t, tr.x, tr.u, tr.state_names, tr.control_names, tr.extra,
                      {"liftoff": 0.12345678901234})


# --- round trips --------------------------------------------------------------------------------
def test_csv_round_trip_is_exact(model, traj, tmp_path):
    path = io.write_csv(traj, tmp_path / "trajectories.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == ["time", *model.state_names, *model.control_names,
                                   "grf/vertical"]
    assert len(lines) == 1 + len(traj.t)
    assert float(lines[1].split(",")[0]) == traj.t[0]
    back = io.read_trajectory(path, model)
    np.testing.assert_array_equal(back.t, traj.t)
    np.testing.assert_array_equal(back.x, traj.x)
    np.testing.assert_array_equal(back.u, traj.u)
    np.testing.assert_array_equal(back["grf/vertical"], traj["grf/vertical"])
    assert back.state_names == model.state_names
    assert back.control_names == model.control_names


def test_csv_is_plain_numeric_table(traj, tmp_path):
    path = io.write_csv(traj, tmp_path / "t.csv")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (len(traj.t), 1 + traj.x.shape[1] + traj.u.shape[1] + 1)


def test_read_without_model_sorts_columns_by_prefix(model, traj, tmp_path):
    back = io.read_trajectory(io.write_csv(traj, tmp_path / "t.csv"))
    assert back.state_names == model.state_names
    assert back.control_names == model.control_names
    assert list(back.extra) == ["grf/vertical"]


def test_sto_round_trip_and_degrees(model, traj, tmp_path):
    path = io.write_sto(traj, tmp_path / "trajectories.sto")
    back = io.read_trajectory(path, model)
    np.testing.assert_allclose(back.t, traj.t, rtol=0, atol=0)
    np.testing.assert_allclose(back.x, traj.x, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(back.u, traj.u)
    assert back.events == {"liftoff": 0.12345678901234}
    # the file itself: q in deg, qdot in deg/s, the rest SI
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    labels = lines[end + 1].split("\t")
    first = [float(v) for v in lines[end + 2].split("\t")]
    row = dict(zip(labels, first, strict=True))
    assert row["q/knee"] == pytest.approx(np.degrees(traj["q/knee"][0]), rel=1e-15)
    assert row["qdot/knee"] == pytest.approx(np.degrees(traj["qdot/knee"][0]), abs=1e-12)
    assert row["tendon_force/VAS"] == traj["tendon_force/VAS"][0]
    assert row["activation/VAS"] == traj["activation/VAS"][0]


def test_sto_header_parses(model, traj, tmp_path):
    path = io.write_sto(traj, tmp_path / "jump.sto")
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    assert lines[0] == "jump"
    header = dict(line.split("=", 1) for line in lines[1:end])
    assert header["version"] == "1"
    assert int(header["nRows"]) == len(traj.t) == len(lines) - end - 2
    assert int(header["nColumns"]) == len(lines[end + 1].split("\t"))
    assert header["inDegrees"] == "yes"
    assert header["musclesim_degrees_columns"].split(",") == [
        n for n in model.state_names if n.startswith(("q/", "qdot/"))]
    assert lines[end + 1].split("\t")[0] == "time"
    name, meta, end_line = io.read_sto_header(path)
    assert (name, meta["nRows"], end_line) == ("jump", str(len(traj.t)), end + 1)


def test_sto_in_radians(model, traj, tmp_path):
    path = io.write_sto(traj, tmp_path / "rad.sto", in_degrees=False)
    assert "inDegrees=no" in path.read_text()
    np.testing.assert_array_equal(io.read_sto(path, model).x, traj.x)


def test_foreign_sto_in_degrees_converts_joint_columns(tmp_path):
    path = tmp_path / "other.sto"
    path.write_text("other\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\n"
                    "time\tq/knee\tactivation/VAS\n0\t-90\t0.5\n0.1\t-45\t0.6\n")
    tr = io.read_sto(path)
    np.testing.assert_allclose(tr["q/knee"], [-np.pi / 2, -np.pi / 4])
    np.testing.assert_allclose(tr["activation/VAS"], [0.5, 0.6])


def test_write_json_is_numpy_safe(tmp_path):
    summary = {"height": np.float64(0.45), "n": np.int64(3), "x": np.arange(3.0),
               "ok": np.bool_(True), "bad": float("nan"), "path": Path("a/b"),
               "nested": {"v": (np.float32(1.5), np.inf)}}
    data = json.loads(io.write_json(summary, tmp_path / "s.json").read_text())
    assert data == {"height": 0.45, "n": 3, "x": [0.0, 1.0, 2.0], "ok": True, "bad": None,
                    "path": "a/b", "nested": {"v": [1.5, None]}}


# --- bad input -----------------------------------------------------------------------------------
def _csv(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "t.csv"
    p.write_text(text)
    return p


def test_missing_file_names_it(tmp_path):
    with pytest.raises(ModelFileError, match="nope.csv: no such file"):
        io.read_trajectory(tmp_path / "nope.csv")


def test_missing_model_column_names_it(model, traj, tmp_path):
    path = io.write_csv(traj, tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    drop = lines[0].split(",").index("tendon_force/GAS")
    path.write_text("\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != drop)
                              for line in lines))
    with pytest.raises(ModelFileError) as e:
        io.read_trajectory(path, model)
    msg = str(e.value)
    assert str(path) in msg and "'tendon_force/GAS'" in msg and "missing" in msg
    assert e.value.field == "tendon_force/GAS" and e.value.row == 1


def test_non_numeric_value_names_row_and_column(tmp_path):
    p = _csv(tmp_path, "time,q/knee\n0,0.1\n0.1,abc\n")
    with pytest.raises(ModelFileError, match=r"t\.csv, row 3, field 'q/knee': 'abc' is not a"):
        io.read_csv(p)


def test_nan_names_row_and_column(tmp_path):
    p = _csv(tmp_path, "time,q/knee\n0,0.1\n0.1,nan\n")
    with pytest.raises(ModelFileError, match=r"row 3, field 'q/knee': value is NaN"):
        io.read_csv(p)


def test_ragged_row_and_missing_time(tmp_path):
    with pytest.raises(ModelFileError, match=r"row 2: 1 values for 2 columns"):
        io.read_csv(_csv(tmp_path, "time,q/knee\n0\n"))
    with pytest.raises(ModelFileError, match=r"field 'time': no 'time' column"):
        io.read_csv(_csv(tmp_path, "t,q/knee\n0,1\n"))
    with pytest.raises(ModelFileError, match=r"row 3, field 'time': time does not increase"):
        io.read_csv(_csv(tmp_path, "time,q/knee\n0.1,1\n0.1,2\n"))
    with pytest.raises(ModelFileError, match="no data rows"):
        io.read_csv(_csv(tmp_path, "time,q/knee\n"))


def test_bad_sto_headers(tmp_path):
    p = tmp_path / "x.sto"
    p.write_text("x\nversion=1\ntime\tq/knee\n0\t1\n")
    with pytest.raises(ModelFileError, match="no 'endheader'"):
        io.read_sto(p)
    p.write_text("x\nnRows=5\nendheader\ntime\tq/knee\n0\t1\n")
    with pytest.raises(ModelFileError, match=r"field 'nRows': header says nRows=5 but the "
                                             r"table has 1"):
        io.read_sto(p)
    p.write_text("x\nendheader\ntime\tq/knee\n0\tfoo\n")
    with pytest.raises(ModelFileError, match=r"x\.sto, row 4, field 'q/knee'"):
        io.read_sto(p)


def test_unknown_suffix(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("time\n0\n")
    with pytest.raises(ModelFileError, match="unknown trajectory format"):
        io.read_trajectory(p)


def test_find_trajectory(traj, tmp_path):
    with pytest.raises(ModelFileError, match="no trajectory in this folder.*trajectories.csv"):
        io.find_trajectory(tmp_path)
    with pytest.raises(ModelFileError, match="no such file or folder"):
        io.find_trajectory(tmp_path / "missing")
    a = io.write_sto(traj, tmp_path / "a.sto")
    assert io.find_trajectory(tmp_path) == a
    io.write_sto(traj, tmp_path / "b.sto")
    with pytest.raises(ModelFileError, match="several .sto files.*a.sto, b.sto"):
        io.find_trajectory(tmp_path)
    c = io.write_csv(traj, tmp_path / "trajectories.csv")
    assert io.find_trajectory(tmp_path) == c
    assert io.find_trajectory(a) == a
