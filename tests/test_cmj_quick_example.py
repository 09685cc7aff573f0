"""``python examples/cmj.py --quick``, the advertised quick try, end to end: it exits 0 with a
passing physical-validity audit (it used to fail its friction check just before lift-off,
before the |F_h(t_f)| terminal constraint)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_quick_run_passes_its_audit(tmp_path):
    spec = importlib.util.spec_from_file_location("cmj_example", ROOT / "examples" / "cmj.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "quick"
    assert mod.main(["--quick", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"]["passed"], summary["audit"]["failed"]
    assert summary["jump_height_m"] > 0.3
    assert abs(summary["ground_reaction"]["fore_aft_bw_min"]) < 1.0
