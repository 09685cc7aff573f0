"""Record the default jump optima the suite holds (tests/test_jump_optima.py).

    .venv/bin/python tests/data/record_jump_optima.py      # ~3 min on 2 cores

Solves the countermovement jump (``solve_cmj``, the default start) and the squat jump
(``examples/squat_jump.py``'s staged solve) by single shooting and writes their optimal nodal
excitations and horizons with the heights and lift-off times they give, the commit and the
machine, to ``jump_optima.json``. Rerun it only when a change is *meant* to move the optima,
and say so in the commit.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples"))

import squat_jump as SJ  # noqa: E402

import musclesim as ms  # noqa: E402
from musclesim.tasks import cmj as C  # noqa: E402


def record(name: str, cmj: C.CMJ, sol) -> dict:
    return {"task": name, "z": [float(v) for v in sol.z],
            "jump_height_m": -float(sol.J) - cmj.standing_com_height,
            "liftoff_time_s": float(sol.tf), "nodes": 21, "steps": C.DEFAULT_STEPS}


def main() -> None:
    model = ms.load_model()
    cmj = C.solve_cmj(model, verbose=False)
    sj = SJ.build(model)
    sol_sj, _ = C.solve_staged(sj, SJ.guess(model, 21, 0.6), verbose=False)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text()
                .splitlines() if ln.startswith("model name")), platform.processor())
    out = {"provenance": {"commit": commit, "date": date.today().isoformat(), "cpu": cpu,
                          "command": "python tests/data/record_jump_optima.py"},
           "cmj": record("countermovement jump", cmj.cmj, cmj.solution),
           "squat_jump": record("squat jump", sj, sol_sj)}
    path = Path(__file__).with_name("jump_optima.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    for k in ("cmj", "squat_jump"):
        print(f"{k}: {100 * out[k]['jump_height_m']:.3f} cm, lift-off "
              f"{out[k]['liftoff_time_s']:.4f} s")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
