"""Analysis of any trajectory: its phases and events, threshold crossings, peaks, and the
provenance a results folder records (model files with their hashes, the optimiser's outcome).

Used by every task: the jump (``tasks/cmj``) adds its own signals on top; a motion that ends in
stance (rising from a chair) uses :func:`movement_peaks` as it stands.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..trajectory import Trajectory


# --- the model's links by joint role ----------------------------------------------------------
def role_links(model) -> dict[str, str]:
    """The link whose frame sits at each joint role (contact, ankle, knee, hip) → link name
    (the child link of that role's joint in the URDF)."""
    pm = model.skeleton.model
    by_joint = {f.parentJoint: f.name for f in pm.frames if f.type.name == "BODY"}
    return {role: by_joint[pm.getJointId(name)] for role, name in model.description.joints.items()}


# --- phases ------------------------------------------------------------------------------------
def liftoff_time(traj: Trajectory) -> float:
    """Lift-off: the ``liftoff`` event if the trajectory has one, else its last sample (s)."""
    return float(traj.events.get("liftoff", traj.t[-1]))


def contact_phase(traj: Trajectory) -> Trajectory:
    """``traj`` from its first sample to lift-off (the state at lift-off interpolated if needed).

    Extra signals are dropped (they may not follow the states' interpolation).
    """
    t_lo = liftoff_time(traj)
    t = np.asarray(traj.t, float)
    if t_lo >= t[-1] - 1e-12:
        return traj
    keep = t < t_lo - 1e-12
    x_lo = np.array([np.interp(t_lo, t, traj.x[:, j]) for j in range(traj.x.shape[1])])
    u_lo = np.array([np.interp(t_lo, t, traj.u[:, j]) for j in range(traj.u.shape[1])])
    return Trajectory(np.append(t[keep], t_lo), np.vstack([traj.x[keep], x_lo]),
                      np.vstack([traj.u[keep], u_lo]), traj.state_names, traj.control_names,
                      {}, dict(traj.events))



# --- crossings and peaks ----------------------------------------------------------------------
def upward_crossing(t: np.ndarray, y: np.ndarray, threshold: float) -> float | None:
    """First time ``y`` rises through ``threshold`` (interpolated); t[0] if it starts above."""
    above = y >= threshold
    if above[0]:
        return float(t[0])
    idx = np.flatnonzero(above)
    if idx.size == 0:
        return None
    k = int(idx[0])
    y0, y1 = float(y[k - 1]), float(y[k])
    frac = (threshold - y0) / (y1 - y0) if y1 != y0 else 1.0
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def first_below(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First time ``y`` falls to ``level`` or below (interpolated); None if it never does."""
    return upward_crossing(t, -np.asarray(y, float), -level)


def moving_mean_peak(t: np.ndarray, y: np.ndarray, window: float) -> float:
    """Largest mean of ``y`` over any ``window``-long interval inside [t0, t_end] (trapezoid).

    Less sensitive than the sample maximum to one-sample impacts (e.g. the heel striking the
    ground); equals the maximum of ``y`` when the trajectory is shorter than the window.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t[-1] - t[0] <= window:
        return float(y.max())
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    starts = t[t <= t[-1] - window]
    return float(np.max((np.interp(starts + window, t, integral)
                         - np.interp(starts, t, integral)) / window))


def joint_angle_ranges(t: np.ndarray, angles_deg: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Per joint (deg, anatomical, 180 = full extension): start, lift-off, min, max, range."""
    out: dict[str, Any] = {}
    for j, a in angles_deg.items():
        a = np.asarray(a, float)
        out[j] = {"start_deg": float(a[0]), "liftoff_deg": float(a[-1]),
                  "min_deg": float(a.min()), "max_deg": float(a.max()),
                  "range_deg": float(a.max() - a.min()),
                  "time_of_min_s": float(t[int(np.argmin(a))]),
                  "beyond_full_extension_deg": float(max(a.max() - 180.0, 0.0))}
    return out


def movement_peaks(model, traj: Trajectory) -> dict[str, float]:
    """The peaks a movement study reports, over the whole trajectory:

    * ``peak_trunk_lean_deg``: the largest forward lean of the trunk (HAT) from upright, deg;
    * ``peak_<joint>_extensor_moment_Nm_per_kg`` for the knee and hip (the muscles' net joint
      moment per leg, counted positive for extension: the model's q has knee extension
      positive, hip flexion and ankle dorsiflexion positive, so the hip's and the ankle's are
      sign-flipped) and ``peak_ankle_plantarflexor_moment_Nm_per_kg``, N m/kg;
    * ``peak_vertical_grf_bw`` and, for a model with a seat, ``peak_seat_force_bw``: body
      weights (the whole body; both feet, both thighs).
    """
    nq, sl, kg, bw = model.nq, model.slices, model.total_mass, model.body_weight
    x = np.column_stack([traj[n] for n in model.state_names])
    tau = np.array([model.muscle_torques(s[:nq], s[sl["tendon_force"]]) for s in x]) / model.legs
    trunk = role_links(model)["hip"]
    lean = [math.atan2(*(model.skeleton.placements(s[:nq])[trunk][[0, 2], 2])) for s in x]
    j = model.joint_index
    out = {"movement_time_s": float(traj.t[-1] - traj.t[0]),
           "peak_trunk_lean_deg": float(np.degrees(max(lean))),
           "peak_ankle_plantarflexor_moment_Nm_per_kg": float(-tau[:, j["ankle"]].min() / kg),
           "peak_knee_extensor_moment_Nm_per_kg": float(tau[:, j["knee"]].max() / kg),
           "peak_hip_extensor_moment_Nm_per_kg": float(-tau[:, j["hip"]].min() / kg),
           "peak_vertical_grf_bw": float(max(model.ground_reaction(s)[1] for s in x) / bw)}
    if model.seat is not None:
        out["peak_seat_force_bw"] = float(max(model.seat_reaction(s)[1] for s in x) / bw)
    return out


# --- provenance --------------------------------------------------------------------------------
def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def model_files(model) -> dict[str, dict[str, Any]]:
    """The model's files (TOML, URDF, muscle and path-point CSVs): path, bytes and SHA-256."""
    d = model.description
    out = {}
    for role, path in (("model_toml", d.file), ("urdf", d.urdf), ("muscles_csv", d.muscles_file),
                       ("path_points_csv", d.path_points_file)):
        p = Path(path)
        out[role] = {"path": str(p), "bytes": p.stat().st_size, "sha256": file_sha256(p)}
    return out


def solver_info(solution) -> dict[str, Any]:
    """The optimiser's outcome as a plain dict (fields missing on ``solution`` become None)."""
    def get(name):
        v = getattr(solution, name, None)
        return v.item() if isinstance(v, np.generic) else v

    success = get("success")
    return {"status": None if success is None else ("converged" if success else "failed"),
            "success": success, "message": get("message"), "iterations": get("nit"),
            "function_evaluations": get("nfev"), "gradient_evaluations": get("ngev"),
            "integrations": get("integrations"), "wall_time_s": get("wall_time"),
            "max_constraint_violation": get("max_violation"), "cost_J": get("J"),
            "final_time_s": get("tf")}
