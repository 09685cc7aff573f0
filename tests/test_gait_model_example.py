"""examples/gait_model.py end to end on its first mesh (50 intervals; on 20 IPOPT needs 380
iterations, 9 min, against 50 here): gait10dof18musc stands on its contact
spheres (a static equilibrium that a 0.5 s simulation keeps to round-off), the push is
simulated, the squat is solved by collocation through musclesim.ocp, checked interval by
interval and audited, and the results folder holds what the README says."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from musclesim.results.io import read_sto

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gait_model")
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "gait_model.py"),
                           "--meshes", "50", "--out", str(out)],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    return out, proc


def test_exit_status_and_progress(run):
    out, proc = run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for line in ("standing equilibrium:", "simulated 0.5 s", "push (", "squat: Radau",
                 "audit: PASSED", "wrote"):
        assert line in proc.stdout


def test_summary_is_physical(run):
    out, _ = run
    s = json.loads((out / "summary.json").read_text())
    assert s["passed"] is True
    assert s["standing"]["residual_max"] < 1e-6
    loads = s["standing"]["sphere_loads_bw"]
    assert sum(loads.values()) == pytest.approx(1.0, rel=1e-9)  # the spheres carry the weight
    assert loads["heel_r"] == pytest.approx(loads["heel_l"], rel=1e-8)
    assert max(s["standing_still"]["max_drift"].values()) < 1e-8
    sq = s["squat"]
    assert sq["stages"][-1]["success"] and sq["audit"]["passed"]
    assert 0.0999 <= sq["measures"]["pelvis_drop_m"] <= 0.11  # ends 10 cm lower (may dip below)
    knee = sq["measures"]["range_deg/knee_angle_r"]
    assert -120.0 <= knee[0] < -30.0  # a squat bends the knees
    assert sq["interval_defects"]["max_q"] < 5e-3


def test_files(run):
    out, _ = run
    for name in ("summary.json", "trajectories.sto", "trajectories.csv", "push.sto",
                 "standing_still.sto", "squat_signals.png", "replay.html", "push.html"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    traj = read_sto(out / "trajectories.sto")
    assert np.degrees(traj["q/knee_angle_r"]).min() < -30.0  # read back in radians
    html = (out / "replay.html").read_text()
    assert "http://" not in html.split("<script")[0] and len(html) > 100_000


def test_bad_arguments_exit_2():
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "gait_model.py"),
                           "--depth", "-0.1", "--out", "/tmp/never"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and "--depth" in proc.stderr and "Traceback" not in proc.stderr
