"""The jumps keep their numbers (issue 19: restructuring must not move them).

``tests/data/jump_optima.json`` holds the optimal nodal excitations of the default
countermovement jump and of the squat jump as single shooting found them (its provenance: the
commit, the machine, ``tests/data/record_jump_optima.py``). Each is evaluated here on the task's
problem as it is built today, with the task's own method: the jump height (Eq. 33 at lift-off,
above standing) and the lift-off time must be the recorded ones to 1e-8 m and 1e-8 s (round-off;
4199 steps instead of 4200 moves the height by 4e-7 m), and the recorded z must still meet every
constraint. A change to the model files, the model, the task's formulation, the integrator or
the control map moves them and fails here; a change of the optimiser's path does not (the full
solves are the slow tests', whose heights differ by up to 0.12 cm between an AVX2 and an AVX-512
machine from the same code).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from musclesim.ocp import solution_at
from musclesim.tasks import cmj as C

ROOT = Path(__file__).resolve().parents[1]
OPTIMA = json.loads((ROOT / "tests" / "data" / "jump_optima.json").read_text())
sys.path.insert(0, str(ROOT / "examples"))
import squat_jump as SJ  # noqa: E402


def _problem(model, task: str) -> C.CMJ:
    return C.build_problem(model) if task == "cmj" else SJ.build(model)


@pytest.mark.parametrize("task", ["cmj", "squat_jump"])
def test_the_recorded_optimum_gives_the_recorded_jump(model, task):
    rec = OPTIMA[task]
    z = np.array(rec["z"])
    assert z.size == model.nu * rec["nodes"] + 1
    jump = _problem(model, task)
    meth = C.method(model, nodes=rec["nodes"], steps=rec["steps"], verbose=False)
    sol = solution_at(jump.with_horizon(float(z[-1])).problem, meth, z)
    height = -float(sol.J) - jump.standing_com_height
    assert height == pytest.approx(rec["jump_height_m"], abs=1e-8)
    assert float(sol.tf) == pytest.approx(rec["liftoff_time_s"], abs=1e-8)
    assert C.feasible(sol), sol.max_violation
