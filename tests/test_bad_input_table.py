"""The table of mistakes that used to pass in silence or end in a bare traceback: each one now
gets a named error (file, row, field, value) or, for an interrupted run, keeps its work.

Every model-file case breaks one thing in a copy of the shipped ``assets/`` (the ``assets``
fixture) and loads the copy; the command-line cases call the entry points in-process. Add the
next mistake a user makes here.
"""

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
from _model_files import check, edit, line_of, load_error

import musclesim as ms
from musclesim import cli
from musclesim.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, ModelFileError, guarded
from musclesim.model import schema
from musclesim.ocp import ParameterOptimization, solve

ROOT = Path(__file__).resolve().parents[1]


def _example(name: str):
    spec = importlib.util.spec_from_file_location(f"{name}_example",
                                                  ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


lw = _example("leondes_wu")


# --- the model TOML: unknown sections and keys, ranges ------------------------------------------
#: One edit of the shipped jumper.toml each: (old text, new text, the line the error must
#: name (its text), field, words the message must hold).
#: The [ground] friction and [passive_joint_moments] switch, with the line after them ([seat]
#: has keys of the same names).
GROUND_MU = "friction_coefficient = 0.8\n\n[passive_joint_moments]"
PASSIVE_OFF = 'enabled = false\nsource = "Anderson'

TOML_CASES = {
    "misspelt section: an error, not a model without friction":
        ("[ground]", "[groud]", "[groud]", "groud",
         ("unknown section [groud]", "did you mean 'ground'?")),
    "misspelt key beside the right one":
        (GROUND_MU, GROUND_MU.replace("0.8", "0.8\nfriction_coeficient = 0.5"),
         "friction_coeficient", "ground.friction_coeficient",
         ("unknown key", "did you mean 'friction_coefficient'?")),
    "misspelt optional key":
        ("gravity = 9.81", "gravty = 9.81", "gravty", "model.gravty",
         ("unknown key 'gravty' in [model]", "did you mean 'gravity'?")),
    "typo in an option key suggests the option, not a joint":
        (PASSIVE_OFF, PASSIVE_OFF.replace("enabled", "enabeld"), "enabeld",
         "passive_joint_moments.enabeld",
         ("did you mean 'enabled'?",)),
    "two roles on one joint":
        ('knee = "knee"', 'knee = "hip"', 'hip = "hip"', "joints.hip",
         ("joint 'hip' is given two roles, knee and hip",)),
    "the standing posture error echoes the value as written":
        ("hip_flexion_deg = 15.0", "hip_flexion_deg = -10", "hip_flexion_deg",
         "standing.hip_flexion_deg", ("hip_flexion_deg = -10 is outside", "0 to 120 deg")),
    # values outside their range: the value with its unit, and the range
    "tau_rise_s in ms": ("tau_rise_s = 0.02", "tau_rise_s = 20", "tau_rise_s =",
                         "activation.tau_rise_s", ("20 s", "(0, 10] s")),
    "a_min = 1": ("a_min = 0.02", "a_min = 1.0", "a_min =", "activation.a_min",
                  ("1 is outside", "(0, 1)")),
    "negative gravity": ("gravity = 9.81", "gravity = -9.81", "gravity =", "model.gravity",
                         ("-9.81 m/s^2", "(0, 100] m/s^2")),
    "fractional legs": ("legs = 2 ", "legs = 2.5 ", "legs =", "model.legs",
                        ("2.5 is not a whole number", "[1, 2]")),
    "a number in quotes": (GROUND_MU, GROUND_MU.replace("0.8", '"0.8"'),
                           'friction_coefficient = "0.8"', "ground.friction_coefficient",
                           ("'0.8' is not a number",)),
    "unknown equation": ('equation = "eq32"', 'equation = "eq33"', "equation =",
                         "activation.equation", ('"eq31", "eq32"',)),
    "bool in quotes": (PASSIVE_OFF, PASSIVE_OFF.replace("false", '"no"'), 'enabled = "no"',
                       "passive_joint_moments.enabled", ("true, false",)),
}


@pytest.mark.parametrize("case", TOML_CASES)
def test_model_file_mistake_is_named(assets, case):
    old, new, needle, field, words = TOML_CASES[case]
    toml = assets / "jumper.toml"
    edit(toml, old, new)
    check(load_error(assets), toml, line_of(toml, needle), field, *words)


def test_binary_model_file(tmp_path):
    bad = tmp_path / "model.toml"
    bad.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ModelFileError) as info:
        ms.load_model(bad)
    assert "not UTF-8 text" in str(info.value) and str(bad) in str(info.value)


def test_schema_reference_in_assets_readme_is_current():
    readme = (ROOT / "assets" / "README.md").read_text(encoding="utf-8")
    body = readme.split("<!-- schema:begin -->\n", 1)[1].split("<!-- schema:end -->", 1)[0]
    assert body == schema.markdown(), ("assets/README.md's model-file reference is stale: run "
                                       "python -m musclesim.model.schema --write assets/README.md")


def test_every_shipped_key_is_in_the_schema():
    import tomllib

    data = tomllib.loads((ROOT / "assets" / "jumper.toml").read_text(encoding="utf-8"))
    for name, sec in data.items():
        known = {k.name for k in schema.SECTIONS[name].keys}
        entries = schema.SECTIONS[name].joint_entries
        assert set(sec) <= known or entries is not None, (name, set(sec) - known)


# --- the URDF: masses, inertias, limits -------------------------------------------------------
def _shank_inertial(urdf: Path) -> str:
    text = urdf.read_text()
    i = text.index('<link name="shank">')
    return text[text.index("<inertial>", i): text.index("</inertial>", i) + len("</inertial>")]


def test_urdf_without_a_shank_mass(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    block = _shank_inertial(urdf)
    mass = block[block.index("<mass"): block.index("/>", block.index("<mass")) + 2]
    row = line_of(urdf, '<link name="shank">')
    edit(urdf, block, block.replace(mass, ""))
    err = load_error(assets)
    assert err.row is not None and err.row > row
    check(err, urdf, err.row, "link shank: mass", "no <mass value>")


def test_urdf_without_a_shank_inertial(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    edit(urdf, _shank_inertial(urdf), "")
    check(load_error(assets), urdf, line_of(urdf, '<link name="shank">'),
          "link shank: inertial", "no <inertial>", "without mass")


def test_pinocchio_parser_errors_are_not_printed_and_ignored(tmp_path):
    """Below the description's own checks: Skeleton itself refuses what urdfdom complains of."""
    from musclesim.model.skeleton import Skeleton

    urdf = tmp_path / "j.urdf"
    text = (ROOT / "assets" / "urdf" / "jumper.urdf").read_text()
    block = _shank_inertial(ROOT / "assets" / "urdf" / "jumper.urdf")
    mass = block[block.index("<mass"): block.index("/>", block.index("<mass")) + 2]
    urdf.write_text(text.replace(block, block.replace(mass, "")))
    with pytest.raises(ModelFileError, match="URDF parser reports.*shank"):
        Skeleton(str(urdf))


@pytest.mark.parametrize("what,words", [
    ("negative mass", ("mass -7.254 kg is not positive",)),
    ("negative inertia", ("not positive definite",)),
    ("triangle", ("triangle inequality",)),
])
def test_urdf_physically_impossible_inertial(assets, what, words):
    urdf = assets / "urdf" / "jumper.urdf"
    block = _shank_inertial(urdf)
    if what == "negative mass":
        new, field = block.replace('value="7.254', 'value="-7.254'), "link shank: mass"
    else:
        i = block.index("<inertia ")
        el = block[i: block.index("/>", i) + 2]
        moments = ('ixx="-0.1" iyy="0.11838" izz="0.11838"' if what == "negative inertia"
                   else 'ixx="0.01" iyy="0.11838" izz="0.01"')
        new = block.replace(el, f"<inertia {moments} ixy=\"0\" ixz=\"0\" iyz=\"0\"/>")
        field = "link shank: inertia"
    edit(urdf, block, new)
    err = load_error(assets)
    check(err, urdf, err.row, field, *words)


def test_urdf_limits_in_degrees(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    edit(urdf, 'upper="2.094395"', 'upper="120"')
    check(load_error(assets), urdf, line_of(urdf, 'upper="120"'), "joint hip: limit.upper",
          "looks like degrees", "2.0944 rad")


# --- the muscle tables ------------------------------------------------------------------------
def test_two_coincident_path_points(assets):
    pts = assets / "muscles" / "path_points.csv"
    edit(pts, "HAMS,3,shank,-0.02379,0,0.37993", "HAMS,3,shank,-0.03424,0,0.40291")
    check(load_error(assets), pts, line_of(pts, "HAMS,3"), "x_m", "points 2 (row",
          "and 3 coincide in link 'shank'")


def test_path_points_coinciding_across_links_in_the_standing_posture(assets):
    """GAS's origin moved onto its insertion's world position (other links): no NaN moment
    arms, the model refuses the path."""
    import pinocchio as pin

    model = ms.load_model(assets / "jumper.toml")
    q = model.standing_state()[:4]
    insertion = model.path_points_world(q)["GAS"][-1]
    sk = model.skeleton
    data = sk.model.createData()
    pin.framesForwardKinematics(sk.model, data, q)
    local = data.oMf[sk.model.getFrameId("thigh")].actInv(insertion)
    pts = assets / "muscles" / "path_points.csv"
    old = pts.read_text().splitlines()[line_of(pts, "GAS,1,thigh") - 1]
    edit(pts, old, f"GAS,1,thigh,{float(local[0])!r},0,{float(local[2])!r}")
    check(load_error(assets), pts, line_of(pts, "GAS,2"), "x_m",
          "coincide in the standing posture")


def test_half_written_muscle_table_is_blamed_on_the_muscle_table(assets):
    table = assets / "muscles" / "muscles.csv"
    lines = table.read_text().splitlines(keepends=True)
    first_missing = lines[5].split(",")[0]
    table.write_text("".join(lines[:5]))  # written up to the 4th muscle
    err = load_error(assets)
    check(err, table, None, "name", f"no row for muscle '{first_missing}'", "is it complete?")


def test_muscle_table_cut_mid_row(assets):
    table = assets / "muscles" / "muscles.csv"
    text = table.read_text()
    table.write_text(text[: text.index("VAS") + 12])  # VAS,6171,0.0
    err = load_error(assets)
    assert err.file == str(table) and "values for" in str(err)


# --- the command lines -----------------------------------------------------------------------
def test_nodes_1_exits_2_in_every_entry_point(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["cmj", "--nodes", "1", "--out", str(out)]) == EXIT_BAD_INPUT
    assert _example("cmj").main(["--nodes", "1", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("--nodes must be at least 2" in line for line in err)
    assert not out.exists()


def test_bad_model_creates_no_out_folder(tmp_path, capsys):
    bad = tmp_path / "model.toml"
    bad.write_bytes(b"\x00\xff" * 50)
    out = tmp_path / "never"
    assert _example("cmj").main(["--model", str(bad), "--out", str(out)]) == EXIT_BAD_INPUT
    assert cli.main(["cmj", "--model", str(bad), "--out", str(out)]) == EXIT_BAD_INPUT
    assert not out.exists()
    err = capsys.readouterr().err
    assert err.count("not UTF-8 text") == 2 and "Traceback" not in err


def _unfinished_run(out: Path) -> Path:
    ck = out / "checkpoints" / "cmj.nodal.json"
    ck.parent.mkdir(parents=True)
    ck.write_text('{"version": 1}')
    return ck


def test_rerun_of_an_unfinished_out_is_refused_and_keeps_its_checkpoints(tmp_path, capsys):
    out = tmp_path / "run"
    ck = _unfinished_run(out)
    before = (ck.read_bytes(), ck.stat().st_mtime_ns)
    for entry in (lambda a: cli.main(["cmj", *a]), lambda a: _example("cmj").main(a)):
        assert entry(["--out", str(out)]) == EXIT_BAD_INPUT
    assert (ck.read_bytes(), ck.stat().st_mtime_ns) == before
    err = capsys.readouterr().err
    assert err.count("holds the checkpoints of an unfinished run") == 2
    assert "--resume" in err and "--fresh" in err
    # a summary written after the checkpoints marks the run finished: a rerun may replace it
    time.sleep(0.01)
    (out / "summary.json").write_text("{}")
    from musclesim.tasks.cmj.run import unfinished_run

    assert unfinished_run(out) == ""


def test_fresh_discards_and_resume_fresh_exclude_each_other(tmp_path, capsys):
    from musclesim.tasks.cmj import run as cmj_run

    out = tmp_path / "run"
    ck = _unfinished_run(out)
    args = cli.build_parser().parse_args(["cmj", "--out", str(out), "--fresh"])
    cmj_run.check_arguments(args)
    cmj_run.prepare_out(args, echo=lambda m: None)
    assert not ck.exists()
    assert cli.main(["cmj", "--out", str(out), "--fresh", "--resume"]) == EXIT_BAD_INPUT
    assert "exclude each other" in capsys.readouterr().err


def test_export_osim_to_a_folder_or_an_unwritable_path(tmp_path, capsys):
    assert cli.main(["export-osim", str(tmp_path)]) == EXIT_BAD_INPUT
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert cli.main(["export-osim", str(blocker / "m.osim")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert "is a folder" in err[0] and "cannot write the model file" in err[1]


def test_ctrl_c_in_the_jump_prints_one_line_and_exits_130(tmp_path, monkeypatch, capsys):
    """With checkpoints on disk the line says how to continue; without (multi-start workers
    keep none) it does not promise a resume."""
    from musclesim.tasks.cmj import run as cmj_run

    def interrupted_after_a_checkpoint(*a, out, **k):
        ck = Path(out) / "checkpoints" / "cmj.nodal.json"
        ck.parent.mkdir(parents=True, exist_ok=True)
        ck.write_text("{}")
        raise KeyboardInterrupt

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cmj_run, "solve", interrupted_after_a_checkpoint)
    assert _example("cmj").main(["--out", str(tmp_path / "o")]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "cmj: interrupted; rerun with --resume to continue"
    monkeypatch.setattr(cmj_run, "solve", interrupted)
    assert cli.main(["cmj", "--out", str(tmp_path / "p")]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "musclesim cmj: interrupted"


# --- checkpoints: Ctrl-C keeps the work, a corrupt file is set aside --------------------------
_CHILD = """
import sys, time
sys.path.insert(0, {examples!r})
from leondes_wu import build_problem
from musclesim.errors import guarded
from musclesim.ocp import ParameterOptimization, solve
m = ParameterOptimization(nodes=11, tol=1e-10, checkpoint={ck!r}, verbose=False,
                          callback=lambda info: time.sleep(0.25))
sys.exit(guarded("lw", lambda: solve(build_problem(), m) and 0, resumable=True))
"""


def _method(path, **kw) -> ParameterOptimization:
    return ParameterOptimization(nodes=11, tol=1e-10, checkpoint=path, verbose=False, **kw)


def test_sigint_keeps_the_checkpoint_and_resume_finishes_the_run(tmp_path):
    full = solve(lw.build_problem(), _method(tmp_path / "full.json"))
    ck = tmp_path / "run.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD.format(
        examples=str(ROOT / "examples"), ck=str(ck))], env=env, stderr=subprocess.PIPE,
        text=True)
    try:
        deadline, done = time.time() + 120, 0
        while time.time() < deadline and proc.poll() is None and done < 3:
            try:
                done = len(json.loads(ck.read_text())["iterations"])
            except (OSError, ValueError, KeyError):
                done = 0
            time.sleep(0.05)
        assert proc.poll() is None, "the child finished before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == EXIT_INTERRUPTED
    assert err.strip() == "lw: interrupted; rerun with --resume to continue"
    resumed = solve(lw.build_problem(), _method(ck, resume=True))
    np.testing.assert_array_equal(resumed.z, full.z)
    assert resumed.info["replayed"] > 0


class _Stop(Exception):
    pass


def _stop_at(k: int):
    def cb(info) -> None:
        if info.iteration == k and not info.replayed:
            raise _Stop

    return cb


@pytest.mark.parametrize("damage", ["empty", "truncated"])
def test_corrupt_checkpoint_is_named_set_aside_and_the_run_resumes(tmp_path, caplog, damage):
    full = solve(lw.build_problem(), _method(tmp_path / "full.json"))
    ck = tmp_path / "run.json"
    with pytest.raises(_Stop):
        solve(lw.build_problem(), _method(ck, callback=_stop_at(5)))
    text = ck.read_text()
    ck.write_text("" if damage == "empty" else text[: len(text) // 2])
    # and the cache's last line torn, as by a kill mid-write
    cache = tmp_path / "run.json.evals.jsonl"
    cache.write_text(cache.read_text() + '{"type": "eval", "key": "ab')
    with caplog.at_level("WARNING", logger="musclesim.ocp.checkpoint"):
        resumed = solve(lw.build_problem(), _method(ck, resume=True))
    assert str(ck) in caplog.text and "moved aside" in caplog.text
    assert (tmp_path / "run.json.corrupt").exists()
    np.testing.assert_array_equal(resumed.z, full.z)
    assert resumed.info["replayed"] > 0  # the evaluations before the damage were not redone
    # the torn line was cut off, so the lines appended after it read back
    lines = cache.read_text().splitlines()
    assert all(json.loads(line)["type"] in ("eval", "grad") for line in lines)


# --- examples judge their results --------------------------------------------------------------
def test_leondes_wu_names_a_local_optimum():
    j_star = 5.6497
    results = {
        "linear-5": {"J": 6.3, "success": True}, "linear-21": {"J": 5.99, "success": True},
        "linear-41": {"J": 6.1, "success": True},  # above the nested 21-node optimum
        "switching-1-lower": {"J": j_star, "success": True},
        "switching-2-upper": {"J": 7.0, "success": True},
        "switching-3-lower": {"J": 7.0, "success": False},
        # one switch from the upper level cannot reach J*; seen: SLSQP stops at t_s = 5 s
        # (u = +0.8 throughout, J = 233.27), its class's best is t_s = 0 (u = -0.8, 138.43)
        "switching-1-upper": {"J": 233.265, "success": True},
    }
    lw.judge(results, j_star)
    verdict = {k: r["verdict"] for k, r in results.items()}
    assert verdict == {"linear-5": "approximation", "linear-21": "approximation",
                       "linear-41": "local optimum (above linear-21)",
                       "switching-1-lower": "optimum", "switching-2-upper": "local optimum",
                       "switching-3-lower": "not converged",
                       "switching-1-upper": "local optimum (its class reaches 138.4322 at "
                                            "t_s = 0.00 s)"}
    # the scan is an oracle of the lower-first class too: its best is the true optimum
    ts, jl = lw.one_switch_scan("lower")
    assert abs(ts - 1.2626) < 0.01 and jl == pytest.approx(5.649675, rel=1e-3)


def test_guarded_keeps_the_traceback_of_a_bug():
    with pytest.raises(ZeroDivisionError):
        guarded("x", lambda: 1 // 0)


@pytest.mark.parametrize("old,new,field,words", [
    ('<axis xyz="0 1 0"/>', '<axis xyz="1 0 0"/>', "joint knee: axis",
     ("axis xyz = '1 0 0'", "turns every joint about +y")),
    ('<axis xyz="0 1 0"/>', "", "joint knee: axis", ("no <axis> (URDF's default x)",)),
])
def test_urdf_joint_not_about_y(assets, old, new, field, words):
    """The planar model's joints turn about +y; another axis used to surface only when the
    casadi twin was built, without a row."""
    urdf = assets / "urdf" / "jumper.urdf"
    text = urdf.read_text()
    i = text.index('<joint name="knee"')
    j = text.index(old, i)
    row = text[:j].count("\n") + 1 if new else text[:i].count("\n") + 1
    urdf.write_text(text[:j] + new + text[j + len(old):])
    check(load_error(assets), urdf, row, field, *words)


def test_urdf_joint_origin_rotated(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    text = urdf.read_text()
    i = text.index('<joint name="knee"')
    j = text.index('rpy="0 0 0"', i)
    urdf.write_text(text[:j] + 'rpy="0 0.1 0"' + text[j + len('rpy="0 0 0"'):])
    check(load_error(assets), urdf, text[:j].count("\n") + 1, "joint knee: origin.rpy",
          "rotates the joint frame")
