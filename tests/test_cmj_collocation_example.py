"""examples/cmj_collocation.py refuses bad options with one line and exit status 2, before any
solve (a mesh that does not hold the nodes, too few nodes, a missing single-shooting folder)."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("cmj_collocation",
                                                  ROOT / "examples" / "cmj_collocation.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("argv, words", [
    (["--nodes", "1"], "--nodes must be 0 or >= 2"),
    (["--meshes", "50,100"], "multiple of nodes - 1 = 20"),
    (["--meshes", "40,x"], "--meshes must be integers"),
    (["--starts", "9"], "--starts must be 1..5"),
    (["--single-shooting", "/nonexistent/folder"], "cannot read its summary.json"),
])
def test_bad_options_exit_2_with_one_line(example, capsys, argv, words, tmp_path):
    assert example.main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
