"""Forward-simulate the standing jumper and replay it in a browser.

    python examples/replay_simulation.py --out results/replay_simulation
    musclesim replay results/replay_simulation            # the same, live on a meshcat server

Writes ``trajectories.csv``, ``trajectories.sto`` (OpenSim, angles in degrees), ``summary.json``
and ``replay.html`` (self-contained: open it in any browser, no server, no network;
``replay.html#t=0.1`` shows t = 0.1 s paused).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np

import musclesim as ms
from musclesim.results import io, replay

EXTENSORS = ("SOL", "GAS", "VAS", "GMAX")


# %% 1. The excitation: everything off, then the extensors fully on ----------------------------
def relax_then_extend(model: ms.Model, *, switch_s: float = 0.15,
                      low: float = 0.02) -> Callable[[float], np.ndarray]:
    """u(t): every muscle at ``low`` until ``switch_s``, then the extensors at 1 (a squat push)."""
    ext = np.array([name.split("/")[1] in EXTENSORS for name in model.control_names])

    def u(t: float) -> np.ndarray:
        return np.where(ext & (t >= switch_s), 1.0, low)

    return u


# %% 2. Simulate from the paper's standing state ------------------------------------------------
def simulate(model: ms.Model, *, t_final: float = 0.6) -> ms.Trajectory:
    """Fixed-step RK4 from the standing state until lift-off (or ``t_final``)."""
    x0 = model.standing_state()
    return ms.simulate(model, x0, relax_then_extend(model), t_final=t_final)


# %% 3. Files and the replay -------------------------------------------------------------------
def run(out: str | Path, *, speed: float = 1.0) -> dict:
    """Simulate, write the trajectory (CSV, .sto), a JSON summary and ``replay.html``."""
    out = Path(out)
    model = ms.load_model()
    traj = simulate(model)
    io.write_csv(traj, out / "trajectories.csv")
    io.write_sto(traj, out / "trajectories.sto")
    com = np.array([model.center_of_mass(x)[0] for x in traj.x])
    summary = {"t_final_s": traj.t[-1], "events": traj.events, "samples": len(traj.t),
               "com_height_start_m": com[0, 1], "com_height_end_m": com[-1, 1],
               "peak_activation": {m: traj[f"activation/{m}"].max()
                                   for m in model.muscle_names}}
    io.write_json(summary, out / "summary.json")
    html = replay.write_html(model, traj, out / "replay.html", speed=speed,
                             title="musclesim: relax, then extensors on")
    summary["replay_html"] = html
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/replay_simulation", help="output folder")
    parser.add_argument("--speed", type=float, default=1.0, help="playback rate (1 = real time)")
    args = parser.parse_args()
    s = run(args.out, speed=args.speed)
    events = {k: round(float(v), 4) for k, v in s["events"].items()}
    print(f"simulated {s['t_final_s']:.3f} s (events {events}); COM height "
          f"{s['com_height_start_m']:.3f} -> {s['com_height_end_m']:.3f} m")
    print(f"open {s['replay_html']} in a browser (or: musclesim replay {args.out})")
