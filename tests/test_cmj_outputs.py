"""CMJ outputs (summary, CSV/.sto, Figs. 5-8, comparison) on a stand-in forward simulation.

The stand-in is the countermovement excitation profile of ``musclesim.tasks.cmj`` simulated from
the standing state to lift-off (≈ 0.5 s), wrapped in an object with the fields of ``CMJResult``;
a second profile (extensors earlier) plays the bang-bang comparison. No optimisation runs here.
"""

from __future__ import annotations

import argparse
import json
import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import musclesim as ms
from musclesim.cli import build_parser
from musclesim.results import io
from musclesim.results.analysis import contact_phase, upward_crossing
from musclesim.tasks.cmj import build_problem, countermovement_profile
from musclesim.tasks.cmj import report as cmj_report
from musclesim.tasks.cmj import run as cmj_run
from musclesim.tasks.cmj.plots import FIGURES
from musclesim.tasks.cmj.summary import ONSET_THRESHOLD, jump_summary

REQUIRED = ("jump_height_m", "objective_J_m", "liftoff_time_s", "peak_vertical_grf_bw",
            "peak_fore_aft_grf_bw", "peak_com_vertical_acceleration_ms2",
            "countermovement_depth_m", "joint_angles", "muscle_onsets", "solver", "model_files",
            "paper", "subjects")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _fake_result(model, cmj, traj, *, parameterization: str = "linear"):
    """A CMJResult look-alike: J is −(z + ż²/2g) at lift-off, from the Pinocchio model."""
    pos, vel = model.center_of_mass(traj.x[-1])
    J = -(pos[1] + vel[1] ** 2 / (2.0 * model.description.gravity))
    sol = types.SimpleNamespace(success=True, message="stand-in: forward simulation", J=J,
                                z=np.zeros(3), tf=float(traj.t[-1]), nit=0, nfev=1, ngev=0,
                                integrations=1, wall_time=0.0, max_violation=0.0,
                                constraints={})
    return types.SimpleNamespace(model=model, cmj=cmj, solution=sol, trajectory=traj,
                                 starts=[{"start": 0, "J_m": -J, "feasible": True},
                                         {"start": 1, "J_m": -J - 0.012, "feasible": True}],
                                 stages=[{"stage": "stand-in"}],
                                 parameterization=parameterization)


@pytest.fixture(scope="module")
def jump():
    model = ms.load_model()
    cmj = build_problem(model)
    traj = ms.simulate(model, cmj.x0, countermovement_profile(model), 1.5)
    early = countermovement_profile(model, onset={"GMAX": 0.25, "VAS": 0.25, "HAMS": 0.25})
    other = ms.simulate(model, cmj.x0, early, 1.5)
    return types.SimpleNamespace(model=model, cmj=cmj, traj=traj,
                                 result=_fake_result(model, cmj, traj),
                                 other=_fake_result(model, cmj, other,
                                                    parameterization="switching"))


@pytest.fixture(scope="module")
def outputs(jump, tmp_path_factory):
    out = tmp_path_factory.mktemp("cmj")
    paths = cmj_report.write_cmj_outputs(out, jump.result, comparison=jump.other)
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_reject)
    return types.SimpleNamespace(out=out, paths=paths, summary=summary)


def _reject(name):
    raise ValueError(f"non-strict JSON constant {name}")


# --- the summary ----------------------------------------------------------------------------
def test_summary_has_the_issue_fields(outputs):
    s = outputs.summary
    for key in REQUIRED:
        assert key in s, key
    assert set(s["joint_angles"]) == {"ankle", "knee", "hip"}
    for j in s["joint_angles"].values():
        assert j["min_deg"] <= j["start_deg"] <= j["max_deg"]
        assert j["range_deg"] == pytest.approx(j["max_deg"] - j["min_deg"])
    for key in ("status", "message", "iterations", "function_evaluations",
                "gradient_evaluations", "wall_time_s", "max_constraint_violation"):
        assert key in s["solver"], key
    assert s["kind"] == "nodal"
    assert s["paper"]["parameter_optimization_eq32"]["jump_height_m"] == 0.64
    assert s["paper"]["bang_bang_eq31"]["liftoff_time_s"] == 0.87
    assert s["subjects"]["peak_vertical_grf_bw"] == [1.8, 3.2]


def test_model_files_are_hashed(jump, outputs):
    import hashlib

    files = outputs.summary["model_files"]
    d = jump.model.description
    assert {k: v["path"] for k, v in files.items()} == {
        "model_toml": str(d.file), "urdf": str(d.urdf), "muscles_csv": str(d.muscles_file),
        "path_points_csv": str(d.path_points_file)}
    for v in files.values():
        with open(v["path"], "rb") as fh:
            assert v["sha256"] == hashlib.sha256(fh.read()).hexdigest()


def test_jump_height_is_the_apex_of_an_independent_ballistic_flight(jump, outputs):
    """z + ż²/2g at lift-off (twin) vs integrating the flight z̈ = −g (Pinocchio COM state)."""
    model, s = jump.model, outputs.summary
    g = model.description.gravity
    pos, vel = model.center_of_mass(jump.traj.x[-1])
    flight = solve_ivp(lambda t, y: [y[1], -g], (0.0, 2.0), [pos[1], vel[1]], rtol=1e-12,
                       atol=1e-12, events=lambda t, y: y[1], dense_output=True)
    apex = float(flight.y_events[0][0][0])
    standing = float(model.center_of_mass(model.standing_state())[0][1])
    assert s["com"]["apex_height_m"] == pytest.approx(apex, abs=1e-9)
    assert s["jump_height_m"] == pytest.approx(apex - standing, abs=1e-9)
    assert s["com"]["standing_height_m"] == pytest.approx(standing, abs=1e-12)
    # the optimiser's J (here −J of the fake solution) against the trajectory's apex
    assert s["objective_J_m"] == pytest.approx(apex, abs=1e-9)
    assert abs(s["objective_minus_trajectory_apex_m"]) < 1e-9
    assert 0.05 < s["jump_height_m"] < 0.6  # the stand-in jumps ≈ 23 cm


def test_liftoff_time_is_the_trajectory_end(jump, outputs):
    s = outputs.summary
    assert s["liftoff_time_s"] == jump.traj.t[-1] == jump.traj.events["liftoff"]
    assert s["ground_reaction"]["vertical_bw_at_liftoff"] == pytest.approx(0.0, abs=1e-3)


def test_peaks_come_from_the_trajectory_columns(jump, outputs):
    """Peak GRF and COM acceleration equal the written columns' extremes; the columns equal
    the Pinocchio model's GRF (Eq. 35) at sampled instants."""
    model, s = jump.model, outputs.summary
    csv = io.read_trajectory(outputs.out / "trajectories.csv", model)
    assert s["peak_vertical_grf_bw"] == pytest.approx(csv["grf/vertical_bw"].max(), rel=1e-12)
    assert s["peak_fore_aft_grf_bw"] == pytest.approx(np.abs(csv["grf/fore_aft_bw"]).max(),
                                                      rel=1e-12)
    assert s["peak_com_vertical_acceleration_ms2"] == pytest.approx(
        csv["grf/vertical_N"].max() / model.total_mass - model.description.gravity, rel=1e-9)
    for k in np.linspace(0, len(csv.t) - 1, 7).astype(int):
        F = model.ground_reaction(jump.traj.x[k])
        assert csv["grf/fore_aft_N"][k] == pytest.approx(F[0], abs=1e-6 * model.body_weight)
        assert csv["grf/vertical_N"][k] == pytest.approx(F[1], abs=1e-6 * model.body_weight)
    z = csv["com/z_m"]
    assert s["countermovement_depth_m"] == pytest.approx(z[0] - z.min(), abs=1e-12)
    assert csv["percent_contact"][0] == 0.0
    assert csv["percent_contact"][-1] == pytest.approx(100.0)


def test_muscle_onsets_of_the_stand_in_profile(outputs):
    """Excitations ramp from 0 to their level over 40 ms from their onset (cmj.py defaults):
    the threshold is crossed half-way up the ramp for a level of 1."""
    on = outputs.summary["muscle_onsets"]
    assert on["threshold"] == ONSET_THRESHOLD == 0.5
    ex = on["excitation"]["muscles"]
    assert ex["GMAX"]["onset_s"] == pytest.approx(0.32, abs=1e-6)
    assert ex["VAS"]["onset_s"] == pytest.approx(0.32, abs=1e-6)
    assert ex["SOL"]["onset_s"] == pytest.approx(0.37, abs=1e-6)
    assert ex["TA"]["onset_s"] is None and "TA" in on["excitation"]["never_above_threshold"]
    ext = on["excitation"]["uniaxial_extensors"]
    assert ext["proximal_to_distal"] is True
    assert ext["order_resolved"] is False  # GMAX and VAS start together
    assert ext["onset_differences_s"] == pytest.approx([0.0, 0.05], abs=1e-6)
    assert on["excitation"]["order"][-1] == "GAS"  # 0.8 level: crosses 0.5 last
    act = on["activation"]["muscles"]
    for m in ("GMAX", "VAS", "SOL"):  # activation lags excitation (τ_rise = 20 ms)
        assert ex[m]["onset_s"] < act[m]["onset_s"] < ex[m]["onset_s"] + 0.05
        assert act[m]["above_threshold_from_onset_to_liftoff"]


# --- files ------------------------------------------------------------------------------------
def test_every_output_is_written(outputs):
    names = {"summary.json", "trajectories.csv", "trajectories.sto", "replay.html",
             "comparison.json", "comparison.txt", *FIGURES}
    assert names <= {p.name for p in outputs.paths.values()}
    for name in names:
        assert (outputs.out / name).stat().st_size > 0, name


def test_summary_json_is_strict_json(outputs):
    text = (outputs.out / "summary.json").read_text()
    for bad in ("NaN", "Infinity"):
        assert bad not in text
    json.loads(text, parse_constant=_reject)
    assert outputs.summary["files"]["trajectories_sto"] == "trajectories.sto"
    assert outputs.summary["multistart"]["spread_J_m"] == pytest.approx(0.012)


def test_sto_parses_back(jump, outputs):
    back = io.read_trajectory(outputs.out / "trajectories.sto", jump.model)
    np.testing.assert_allclose(back.t, jump.traj.t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.x, jump.traj.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.u, jump.traj.u, rtol=0, atol=1e-15)
    assert back.events["liftoff"] == jump.traj.events["liftoff"]
    q = jump.traj.x[:, jump.model.slices["q"]]
    angles = np.degrees(jump.model.anatomical_angles(q))
    for i, j in enumerate(("ankle", "knee", "hip")):  # written in degrees, read as written
        np.testing.assert_allclose(back[f"angle/{j}_deg"], angles[:, i], atol=1e-9)
    for col in ("grf/vertical_bw", "com/z_m", "com/az_ms2", "percent_contact"):
        assert col in back.extra
    header = (outputs.out / "trajectories.sto").read_text().split("endheader")[0]
    assert "inDegrees=yes" in header and "version=1" in header


def test_figures_are_non_empty_pngs(outputs):
    import matplotlib.image as mpimg

    for name in FIGURES:
        path = outputs.out / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
        img = mpimg.imread(path)
        assert img.shape[0] > 300 and img.shape[1] > 500, name
        assert img[..., :3].std() > 0.05, f"{name} looks blank"


def test_comparison_table_and_json(outputs):
    table = (outputs.out / "comparison.txt").read_text()
    assert "parameter optimisation, Eq. 32" in table and "bang-bang, Eq. 31" in table
    assert "64.0" in table and "61.0" in table and "1.030" in table and "0.870" in table
    comp = json.loads((outputs.out / "comparison.json").read_text(), parse_constant=_reject)
    assert [c["kind"] for c in comp["solutions"]] == ["nodal", "bang_bang"]
    assert comp["solutions"][0]["jump_height_m"] == pytest.approx(
        outputs.summary["jump_height_m"])
    assert comp["solutions"][1]["liftoff_time_s"] < comp["solutions"][0]["liftoff_time_s"]


# --- pieces -----------------------------------------------------------------------------------
def test_contact_phase_stops_at_liftoff(jump):
    """A trajectory running past lift-off is cut there, the last state interpolated."""
    t = jump.traj
    cut = 0.4
    longer = ms.Trajectory(t.t, t.x, t.u, t.state_names, t.control_names, {},
                           {"liftoff": cut})
    ct = contact_phase(longer)
    assert ct.t[-1] == cut and np.all(ct.t[:-1] < cut)
    k = np.searchsorted(t.t, cut)
    lam = (cut - t.t[k - 1]) / (t.t[k] - t.t[k - 1])
    np.testing.assert_allclose(ct.x[-1], (1 - lam) * t.x[k - 1] + lam * t.x[k], rtol=1e-12)
    s = jump_summary(jump.model, longer)
    assert s["liftoff_time_s"] == cut and s["objective_J_m"] is None


def test_upward_crossing():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert upward_crossing(t, np.array([0.0, 0.2, 0.8, 1.0]), 0.5) == pytest.approx(1.5)
    assert upward_crossing(t, np.array([0.6, 0.2, 0.8, 1.0]), 0.5) == 0.0
    assert upward_crossing(t, np.zeros(4), 0.5) is None


def test_cli_and_example_share_the_options():
    args = build_parser().parse_args(["cmj", "--out", "x", "--nodes", "11", "--quick",
                                      "--resume", "--bang-bang", "--starts", "3", "--seed", "7"])
    assert (args.out, args.nodes, args.quick, args.resume, args.bang_bang, args.starts,
            args.seed) == ("x", 11, True, True, True, 3, 7)
    p = argparse.ArgumentParser()
    cmj_run.add_arguments(p)
    d = p.parse_args([])
    assert (d.out, d.nodes, d.quick, d.resume, d.bang_bang, d.starts, d.seed) == (
        "results/cmj", 21, False, False, False, 1, 0)


def test_run_with_bang_bang_writes_both(jump, tmp_path, monkeypatch):
    """``--bang-bang``: the nodal solve, then the Eq. 31 comparator started from it; both
    written (bang-bang in DIR/bang_bang) and tabulated together."""
    from musclesim.tasks.cmj import strategy

    calls = []

    def fake_solve_cmj(model=None, *, checkpoint=None, **kw):
        calls.append(("nodal", checkpoint))
        return jump.result

    def fake_bang_bang(model, nodal, **kw):
        calls.append(("bang_bang", nodal is jump.result))
        return jump.other

    monkeypatch.setattr(strategy, "solve_cmj", fake_solve_cmj)
    monkeypatch.setattr(strategy, "solve_bang_bang_event", fake_bang_bang)
    solved = cmj_run.solve(jump.model, out=tmp_path, quick=True, bang_bang=True)
    assert calls == [("nodal", str(tmp_path / "checkpoints" / "cmj")), ("bang_bang", True)]
    assert set(solved.wall_times_s) == {"nodal", "bang_bang"}
    paths = cmj_run.write(tmp_path, solved)
    bb = json.loads((tmp_path / "bang_bang" / "summary.json").read_text())
    main = json.loads((tmp_path / "summary.json").read_text())
    assert bb["kind"] == "bang_bang" and main["kind"] == "nodal"
    assert "bang-bang, Eq. 31" in cmj_run.table(paths)


def test_audit_decides_the_exit_status(tmp_path):
    """A result that fails its audit exits 3 naming the failing checks; --allow-invalid keeps
    it (status 0) with a warning; the CLI and the example take the flag."""
    (tmp_path / "bang_bang").mkdir()
    good = {"audit": {"passed": True, "failed": []}}
    bad = {"audit": {"passed": False, "failed": ["joint_range/hip", "friction"]}}
    io.write_json(good, tmp_path / "summary.json")
    io.write_json(bad, tmp_path / "bang_bang" / "summary.json")
    paths = {"summary_json": tmp_path / "summary.json",
             "bang_bang/summary_json": tmp_path / "bang_bang" / "summary.json"}
    said: list[str] = []
    assert cmj_run.audit_status(paths, echo=said.append) == 3
    assert "joint_range/hip, friction" in said[0] and "bang_bang" in said[0]
    said.clear()
    assert cmj_run.audit_status(paths, allow_invalid=True, echo=said.append) == 0
    assert said[0].startswith("WARNING: kept on purpose")
    assert cmj_run.audit_status({"summary_json": tmp_path / "summary.json"}) == 0
    args = build_parser().parse_args(["cmj", "--allow-invalid", "--model", "m.toml"])
    assert args.allow_invalid and args.model == "m.toml"


def test_bad_flags_are_named_before_any_work(tmp_path):
    p = argparse.ArgumentParser()
    cmj_run.add_arguments(p)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for argv, words in ((["--nodes", "1"], "--nodes must be at least 2"),
                        (["--starts", "0"], "--starts must be at least 1"),
                        (["--workers", "0"], "--workers must be at least 1"),
                        (["--out", str(blocker / "sub")], "cannot be made"),
                        (["--out", str(blocker)], "is a file, not a folder")):
        with pytest.raises(ms.MusclesimError, match=words):
            cmj_run.check_arguments(p.parse_args(["--out", str(tmp_path / "o"), *argv]))
    assert not (tmp_path / "o").exists()  # checked, not made
    said: list[str] = []
    args = p.parse_args(["--out", str(tmp_path / "new"), "--resume"])
    cmj_run.check_arguments(args)
    cmj_run.prepare_out(args, echo=said.append)
    assert said and "no checkpoints" in said[0] and "starting afresh" in said[0]
