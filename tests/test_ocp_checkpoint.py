"""Checkpoint and resume: an interrupted run, resumed, ends exactly where the full run ends."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from musclesim.errors import MusclesimError
from musclesim.ocp import ParameterOptimization, solve

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("leondes_wu", ROOT / "examples" / "leondes_wu.py")
lw = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lw)


class Stop(Exception):
    pass


def _stop_at(k: int):
    def cb(info) -> None:
        if info.iteration == k and not info.replayed:
            raise Stop(f"interrupted at iteration {k}")

    return cb


def method(path, **kw) -> ParameterOptimization:
    return ParameterOptimization(nodes=11, tol=1e-10, checkpoint=path, verbose=False, **kw)


def test_resume_after_exception_gives_identical_answer(tmp_path) -> None:
    full = solve(lw.build_problem(), method(tmp_path / "full.json"))
    ck = tmp_path / "run.json"
    with pytest.raises(Stop):
        solve(lw.build_problem(), method(ck, callback=_stop_at(6)))
    doc = json.loads(ck.read_text())
    assert [it["iteration"] for it in doc["iterations"]] == list(range(1, 7))
    assert doc["settings"]["nodes"] == 11 and len(doc["iterations"][-1]["z"]) == 11
    resumed = solve(lw.build_problem(), method(ck, resume=True))
    assert resumed.success
    np.testing.assert_array_equal(resumed.z, full.z)
    assert resumed.J == full.J and resumed.nit == full.nit
    assert resumed.nfev == full.nfev and resumed.ngev == full.ngev
    assert resumed.info["replayed"] > 0
    assert len(json.loads(ck.read_text())["iterations"]) == full.nit


def test_resume_refuses_other_settings(tmp_path) -> None:
    ck = tmp_path / "run.json"
    with pytest.raises(Stop):
        solve(lw.build_problem(), method(ck, callback=_stop_at(2)))
    with pytest.raises(MusclesimError, match="different settings"):
        solve(lw.build_problem(), ParameterOptimization(nodes=5, checkpoint=ck, resume=True,
                                                        verbose=False))


_CHILD = """
import sys, time
sys.path.insert(0, {examples!r})
from leondes_wu import build_problem
from musclesim.ocp import ParameterOptimization, solve
solve(build_problem(), ParameterOptimization(nodes=11, tol=1e-10, checkpoint={ck!r},
      verbose=False, callback=lambda info: time.sleep(0.25)))
"""


def test_resume_after_the_process_is_killed(tmp_path) -> None:
    full = solve(lw.build_problem(), method(tmp_path / "full.json"))
    ck = tmp_path / "killed.json"
    code = _CHILD.format(examples=str(ROOT / "examples"), ck=str(ck))
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.time() + 120
        done = 0
        while time.time() < deadline and proc.poll() is None:
            try:
                done = len(json.loads(ck.read_text())["iterations"])
            except (OSError, ValueError, KeyError):
                done = 0
            if done >= 4:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the child finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert 4 <= done < full.nit
    resumed = solve(lw.build_problem(), method(ck, resume=True))
    np.testing.assert_array_equal(resumed.z, full.z)
    assert resumed.J == full.J and resumed.nit == full.nit
