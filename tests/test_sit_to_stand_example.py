"""examples/sit_to_stand.py end to end for one criterion (slow: ~40 s): it exits 0, writes its
files, and the rise it writes passes its audit, leaves the seat and ends standing still in
the model's standing posture."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import musclesim as ms
from musclesim.results.io import read_trajectory

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_minimum_effort_rise_end_to_end(tmp_path):
    out = tmp_path / "sts"
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "sit_to_stand.py"),
                          "--criteria", "effort", "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    s = json.loads((out / "effort" / "summary.json").read_text())
    assert s["audit"]["passed"] and s["stages"][-1]["success"]
    assert 0.3 < s["measures"]["seat_off_s"] < 1.5
    assert (out / "effort" / "fig_stick_figures.png").stat().st_size > 10_000
    m = ms.load_model().with_seat().with_wraps()
    traj = read_trajectory(out / "effort" / "trajectories.csv", m)
    stand = m.standing_state()
    for role in ("ankle", "knee", "hip"):
        i = m.joint_index[role]
        assert traj.x[-1, i] == pytest.approx(stand[i], abs=1e-6)
    assert np.abs(traj.x[-1, m.nq:2 * m.nq]).max() < 1e-6
    assert m.seat_reaction(traj.x[0])[1] > 0.5 * m.body_weight  # starts seated
    assert m.seat_reaction(traj.x[-1])[1] == pytest.approx(0.0, abs=1e-6)  # ends off it
    # the folder replays with its seat and wraps (musclesim replay reads the variant back)
    from musclesim.cli import main

    html = tmp_path / "r.html"
    assert main(["replay", str(out / "effort"), "--html", str(html)]) == 0
    assert html.stat().st_size > 100_000
