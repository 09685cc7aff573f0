"""``examples/gait_model.py``: gait10dof18musc standing on contact spheres, simulated, and
squatting with least effort (solved by Radau collocation through ``musclesim.ocp.solve``),
audited and written to a results folder.

Steps (each prints a line as it goes):

1. the model: the file read (:func:`~.model.gait_system`);
2. quiet standing: the least-effort static equilibrium (:func:`~.squat.standing`);
3. two forward simulations of 0.5 s with the standing excitations held (Radau): from the
   equilibrium itself (``standing_still``: it must stay put), and after a push (``push``:
   the pelvis given ``--push`` m/s forward at t = 0; no feedback, so it shows how the held
   muscles and the feet respond: its audit is reported, not required to pass);
4. the squat: the least-effort motion from standing to the squatting equilibrium (pelvis
   ``--depth`` lower) in ``--duration`` s, on the meshes ``--meshes`` (each warm-started from
   the last), checked interval by interval with Radau and audited
   (:func:`~.audit.audit_motion`).

Outputs in ``--out``: ``summary.json``; the squat as ``trajectories.sto`` (OpenSim Storage,
angles in degrees) and ``trajectories.csv`` (SI), the simulations as ``standing_still`` and
``push`` ``.sto``/``.csv``; ``squat_signals.png``; the replays ``replay.html`` (the squat) and
``push.html`` (meshcat, self-contained). Exit status 0 when every solve converged and the
squat's audit passed (the push's audit is reported), 3 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ...arguments import counts_from
from ...errors import MusclesimError
from ...ocp.collocation import DirectCollocation, solve_meshes
from ...results.io import write_csv, write_json, write_sto
from ...trajectory import Trajectory
from .audit import audit_motion, motion_measures
from .model import MODEL_FILE, gait_system
from .squat import DEPTH, DURATION, squat_guess, squat_problem, standing, state_bounds

SIMULATION_S = 0.5


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="examples/gait_model.py", description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(MODEL_FILE), help="the .osim file (gait10dof18musc)")
    p.add_argument("--out", default="results/gait_model", help="results folder")
    p.add_argument("--meshes", default="50,100", help="collocation intervals, coarse to fine")
    p.add_argument("--depth", type=float, default=DEPTH, help="pelvis drop of the squat, m")
    p.add_argument("--duration", type=float, default=DURATION, help="squat duration, s")
    p.add_argument("--push", type=float, default=0.05, help="forward pelvis speed of the push, m/s")
    p.add_argument("--no-replay", action="store_true", help="skip the HTML replays")
    return p


def _say(text: str) -> None:
    print(text, flush=True)


def _posture(system, x: np.ndarray) -> dict[str, float]:
    """Coordinates by name: translations in m, rotations in degrees (``<name>_deg``)."""
    out = {}
    for k, c in enumerate(system.coordinate_names):
        if system.skeleton.coordinates[c].kind == "translational":
            out[c] = float(x[k])
        else:
            out[f"{c}_deg"] = float(np.degrees(x[k]))
    return out


def _write_motion(out: Path, name: str, traj: Trajectory, system) -> dict[str, str]:
    X = np.column_stack([traj[n] for n in system.state_names])
    U = np.column_stack([traj[n] for n in system.control_names])
    full = Trajectory(traj.t, X, U, system.state_names, system.control_names,
                      extra=system.extras(X, U))
    return {"sto": str(write_sto(full, out / f"{name}.sto")),
            "csv": str(write_csv(full, out / f"{name}.csv"))}


def _replay(out: Path, name: str, traj: Trajectory, system, title: str) -> str | None:
    from ...exchange.osim_muscles import OsimMuscles
    from ...results.osim_replay import write_osim_html

    muscles = OsimMuscles(str(system.path), list(system.muscles))
    path = write_osim_html(system.skeleton, system.paths, system.contacts, traj,
                           out / f"{name}.html", muscles=muscles, title=title)
    return str(path)


def _figure(out: Path, system, traj: Trajectory) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    X = np.column_stack([traj[n] for n in system.state_names])
    U = np.column_stack([traj[n] for n in system.control_names])
    ex = system.extras(X, U)
    t = traj.t
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for c in ("pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
              "lumbar_extension"):
        ax[0, 0].plot(t, np.degrees(traj[f"q/{c}"]), label=c)
    ax[0, 0].set(title="joint angles (right side)", xlabel="t [s]", ylabel="deg")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].plot(t, traj["q/pelvis_ty"], label="pelvis height")
    ax[0, 1].plot(t, ex["com/y"], label="COM height")
    ax[0, 1].set(title="heights", xlabel="t [s]", ylabel="m")
    ax[0, 1].legend(fontsize=8)
    for m in system.muscle_names:
        if m.endswith("_r"):
            ax[1, 0].plot(t, traj[f"activation/{m}"], label=m[:-2])
    ax[1, 0].set(title="activations (right side)", xlabel="t [s]", ylim=(0, 1))
    ax[1, 0].legend(fontsize=8, ncol=2)
    bw = system.weight
    for c in system.contacts:
        ax[1, 1].plot(t, ex[f"contact/{c.name}/Fy"] / bw, label=f"{c.sphere.name} vertical")
        ax[1, 1].plot(t, ex[f"contact/{c.name}/Fx"] / bw, "--", label=f"{c.sphere.name} fore-aft")
    ax[1, 1].set(title="sphere forces", xlabel="t [s]", ylabel="BW")
    ax[1, 1].legend(fontsize=7, ncol=2)
    fig.suptitle("gait10dof18musc: least-effort squat")
    path = out / "squat_signals.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def run(args: argparse.Namespace) -> int:
    meshes = counts_from("--meshes", args.meshes)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"task": "gait10dof18musc standing and squat",
                               "model_file": str(args.model)}
    t0 = time.perf_counter()
    system = gait_system(args.model)
    _say(f"model: {Path(args.model).name}: {system.nq} coordinates, {len(system.muscles)} "
         f"muscles, {len(system.contacts)} contact spheres, mass {system.mass:.2f} kg")
    stand = standing(system)
    f_stand = system.outputs(stand.state, stand.control)["contact_forces"][:, 1] / system.weight
    _say(f"standing equilibrium: {stand.iterations} IPOPT iterations, residual "
         f"{np.abs(stand.residual).max():.2g} N; sphere loads "
         + ", ".join(f"{c.sphere.name} {f:.2f}" for c, f in zip(system.contacts, f_stand,
                                                                 strict=True)) + " BW")
    summary["standing"] = {"posture": _posture(system, stand.state),
                           "activation": dict(zip(system.muscle_names,
                                                  stand.control[:len(system.muscles)].tolist(),
                                                  strict=True)),
                           "lumbar_control": float(stand.control[-1]),
                           "sphere_loads_bw": dict(zip([c.sphere.name for c in system.contacts],
                                                       f_stand.tolist(), strict=True)),
                           "residual_max": float(np.abs(stand.residual).max())}
    files: dict[str, Any] = {}
    still = system.simulate(stand.state, stand.control, SIMULATION_S, name="standing_still")
    drift = np.abs(still.x[:, :system.nq] - stand.state[:system.nq]).max(axis=0)
    _say(f"simulated {SIMULATION_S} s from it: largest drift {drift.max():.2g} (rad or m)")
    summary["standing_still"] = {"max_drift": dict(zip(system.coordinate_names, drift.tolist(),
                                                       strict=True))}
    files["standing_still"] = _write_motion(out, "standing_still", still, system)
    x_push = stand.state.copy()
    x_push[system.nq + system.coordinate_names.index("pelvis_tx")] = args.push
    push = system.simulate(x_push, stand.control, SIMULATION_S, name="push")
    pm = motion_measures(system, push)
    pa = audit_motion(system, push)
    _say(f"push ({args.push} m/s forward): pelvis moved {pm['pelvis_forward_m'] * 100:.1f} cm, "
         f"COM dropped {pm['com_drop_m'] * 100:.1f} cm in {SIMULATION_S} s; audit "
         f"{'passed' if pa.passed else 'FAILED: ' + ', '.join(c.name for c in pa.failures)}")
    summary["push"] = {"speed_m_s": args.push, "measures": pm, "audit": pa.to_dict()}
    files["push"] = _write_motion(out, "push", push, system)
    squat_end = standing(system, pelvis_height=float(stand.state[1]) - args.depth)
    _say(f"squat equilibrium ({args.depth * 100:.0f} cm lower): "
         + ", ".join(f"{k} {v:.1f}" for k, v in _posture(system, squat_end.state).items()
                     if k.endswith("_r_deg") or k == "pelvis_tilt_deg"))
    problem = squat_problem(system, stand, squat_end, duration=args.duration)
    method = DirectCollocation(intervals=meshes[0], degree=3, state_bounds=state_bounds(system),
                               max_iter=1000, tol=1e-6, verbose=False,
                               path_points="collocation")
    _say(f"squat: Radau collocation on {meshes} intervals (IPOPT, exact Hessian) ...")
    stages = solve_meshes(problem, method, squat_guess(system, stand, squat_end,
                                                       args.duration), meshes)
    for N, s in zip(meshes, stages, strict=False):
        _say(f"  N = {N}: {s.message}, J = {s.J:.6g}, {s.nit} iterations, {s.wall_time:.1f} s, "
             f"violation {s.max_violation:.2g}")
    sol = stages[-1]
    traj = sol.trajectory
    N = int(sol.info["intervals"])
    t_mesh = np.linspace(0.0, float(sol.tf), N + 1)
    idx = [int(np.argmin(np.abs(traj.t - tk))) for tk in t_mesh]
    iv = system.interval_defects(t_mesh, traj.x[idx], sol.controls)
    aud = audit_motion(system, traj, intervals=iv, at_rest=True)
    measures = motion_measures(system, traj)
    _say(aud.table())
    summary["squat"] = {
        "depth_m": args.depth, "duration_s": args.duration,
        "end_posture": _posture(system, squat_end.state),
        "stages": [{"intervals": n, "success": bool(s.success), "message": s.message,
                    "J": float(s.J), "iterations": int(s.nit), "wall_time_s": float(s.wall_time),
                    "max_violation": float(s.max_violation)}
                   for n, s in zip(meshes, stages, strict=False)],
        "interval_defects": {k: v for k, v in iv.items() if k not in ("defects", "trajectory")},
        "measures": measures, "audit": aud.to_dict()}
    files["squat"] = _write_motion(out, "trajectories", traj, system)
    files["figure"] = _figure(out, system, traj)
    if not args.no_replay:
        files["replay_squat"] = _replay(out, "replay", traj, system, "gait10dof18musc squat")
        files["replay_push"] = _replay(out, "push", push, system, "gait10dof18musc push")
    summary["files"] = files
    summary["wall_time_s"] = time.perf_counter() - t0
    ok = all(s.success for s in stages) and len(stages) == len(meshes) and aud.passed
    summary["passed"] = bool(ok)
    write_json(summary, out / "summary.json")
    _say(f"wrote {out} in {summary['wall_time_s']:.0f} s: "
         f"{'all solved and audited' if summary['passed'] else 'NOT all passed (exit 3)'}")
    return 0 if summary["passed"] else 3


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if not args.depth > 0 or not args.duration > 0:
            raise MusclesimError(f"--depth and --duration must be > 0, got {args.depth} m and "
                                 f"{args.duration} s")
        return run(args)
    except MusclesimError as exc:
        print(f"examples/gait_model.py: {exc}", file=sys.stderr)
        return 2
