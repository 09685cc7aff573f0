"""The gait10dof18musc squat (musclesim/tasks/gait_model) from four different starts on 50
intervals: does collocation find one optimum? Run: ``.venv/bin/python
benchmarks/gait_squat_starts.py`` (about 2 min on 2 cores).

Measured 2026-12-24 on the 2-core AMD EPYC machine:

    line: J=0.044889, 50 iterations, 33 s; half depth at 0.863 s, max pelvis tilt 15.2 deg
    line, a = e = 0.1: J=0.044890, 53 iterations, 33 s; 0.863 s, 15.2 deg
    late line (hold 0.5 s): J=0.044890, 73 iterations, 39 s; 0.863 s, 15.2 deg
    early line (squat by 0.4 s): J=0.044889, 49 iterations, 34 s; 0.863 s, 15.2 deg
"""

from __future__ import annotations

import time

import numpy as np

from musclesim.ocp import solve
from musclesim.ocp.collocation import DirectCollocation
from musclesim.tasks.gait_model.model import gait_system
from musclesim.tasks.gait_model.squat import squat_guess, squat_problem, standing, state_bounds
from musclesim.trajectory import Trajectory


def _ramp(system, start, end, t: np.ndarray, t0: float, t1: float) -> Trajectory:
    """Standing until t0, the straight line to the squat between t0 and t1, held after."""
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    n = system.nq
    X = start.state[None, :] + s[:, None] * (end.state - start.state)[None, :]
    moving = ((t >= t0) & (t <= t1))[:, None]
    X[:, n:2 * n] = np.where(moving, (end.state[:n] - start.state[:n]) / (t1 - t0), 0.0)
    U = start.control[None, :] + s[:, None] * (end.control - start.control)[None, :]
    return Trajectory(t, X, U, system.state_names, system.control_names)


def main() -> None:
    system = gait_system()
    stand = standing(system)
    squat = standing(system, pelvis_height=float(stand.state[1]) - 0.10)
    problem = squat_problem(system, stand, squat)
    method = DirectCollocation(intervals=50, degree=3, state_bounds=state_bounds(system),
                               max_iter=400, tol=1e-6, verbose=False,
                               path_points="collocation")
    line = squat_guess(system, stand, squat)
    low = Trajectory(line.t, line.x.copy(), line.u.copy(), line.state_names, line.control_names)
    nq, nm = system.nq, len(system.muscles)
    low.x[:, 2 * nq:2 * nq + nm] = 0.1
    low.u[:, :nm] = 0.1
    starts = {"line": line, "line, a = e = 0.1": low,
              "late line (hold 0.5 s)": _ramp(system, stand, squat, line.t, 0.5, 1.0),
              "early line (squat by 0.4 s)": _ramp(system, stand, squat, line.t, 0.0, 0.4)}
    iy = system.state_names.index("q/pelvis_ty")
    it = system.state_names.index("q/pelvis_tilt")
    for name, start in starts.items():
        t0 = time.perf_counter()
        sol = solve(problem, method, start)
        tr = sol.trajectory
        half = tr.t[int(np.argmax(tr.x[:, iy] < stand.state[1] - 0.05))]
        print(f"{name}: {sol.message}, J={sol.J:.6f}, {sol.nit} iterations, "
              f"{time.perf_counter() - t0:.0f} s; half depth at {half:.3f} s, max pelvis tilt "
              f"{np.degrees(tr.x[:, it].max()):.1f} deg", flush=True)


if __name__ == "__main__":
    main()
