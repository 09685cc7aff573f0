"""``python examples/cmj.py --quick``, the advertised quick try, end to end (one coarse solve,
about 20-30 s): it exits 0 with a passing physical-validity audit (it used to fail its friction
check just before lift-off, before the |F_h(t_f)| terminal constraint), converges, meets
F_v(t_f) = 0 to 1e-3 BW with F_v >= 0 in contact, and its outputs agree with its own J (Eq. 33).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from musclesim.tasks.cmj.plots import FIGURES

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _reject(name):
    raise ValueError(f"non-strict JSON constant {name}")


def test_quick_run_passes_its_audit(tmp_path):
    spec = importlib.util.spec_from_file_location("cmj_example", ROOT / "examples" / "cmj.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "quick"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text(), parse_constant=_reject)
    assert s["audit"]["passed"], s["audit"]["failed"]
    assert s["solver"]["success"], s["solver"]["message"]
    assert s["jump_height_m"] > 0.3
    assert abs(s["ground_reaction"]["fore_aft_bw_min"]) < 1.0
    assert abs(s["ground_reaction"]["vertical_bw_at_liftoff"]) <= 1e-3
    assert s["ground_reaction"]["min_vertical_bw_during_contact"] >= -1e-3
    assert abs(s["objective_minus_trajectory_apex_m"]) < 1e-3
    assert s["liftoff_time_s"] == pytest.approx(s["solver"]["final_time_s"])
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE, name
