"""What a countermovement jump did: the numbers of the paper's Results section, from a trajectory.

:func:`jump_summary` turns a jump trajectory (t = 0 standing still, to lift-off) into a plain
``dict`` ready for :func:`musclesim.results.io.write_json`; :func:`derived_signals` gives the
per-sample signals behind it (GRF, COM, anatomical joint angles, percent of ground contact time)
to add to the trajectory as extra columns before writing CSV/.sto.

Definitions (all SI inside; degrees only for the anatomical joint angles, as people read them)

* **Ground contact phase**: from the trajectory's first sample (the static standing state,
  t = 0) to lift-off, ``traj.events["liftoff"]`` if present, else the trajectory's last sample.
  Samples after lift-off (a forward simulation run past it) are ignored by the summary.
* **Percent of ground contact time**: 0 % at the first sample, 100 % at lift-off. The paper's
  Figs. 5–8 put 0 % where the vertical ground force first drops to 95 % of body weight for
  the *subjects*; for the *model* the paper holds static equilibrium up to 0 %, i.e. its 0 % is
  the start of the simulation, which is what we use. The 95 % BW instant of our trajectory is
  reported too (``paper_zero_percent``) so the subjects' convention can be applied.
* **Jump height** (Eq. 33): the COM apex of the ballistic flight after lift-off,
  z(t_lo) + ż(t_lo)²/(2g), minus the standing COM height (the COM height of the first sample
  unless ``standing_com_height`` is given).
* **Countermovement depth**: standing COM height minus the lowest COM height during contact.
* **GRF** (Eq. 35): F = m_total (a_COM + g e_z), in N and in body weights; the peak fore-aft
  force is the largest |F_h|.
* **Muscle onset**: the first time the signal (excitation u or activation a) rises through
  ``ONSET_THRESHOLD`` (0.5, i.e. half of full excitation) after the start of the countermovement
  (t = 0), linearly interpolated between samples. A signal already at or above the threshold at
  t = 0 has onset 0 (flagged ``above_threshold_at_start``); one that never reaches it has onset
  ``None``. The order lists the muscles with an onset, earliest first.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ...results.analysis import (
    contact_phase,
    first_below,
    joint_angle_ranges,
    liftoff_time,
    model_files,
    moving_mean_peak,
    upward_crossing,
)
from ...trajectory import Trajectory

log = logging.getLogger("musclesim.tasks.cmj.summary")

#: Threshold (dimensionless, 0..1) an excitation or activation must rise through for an onset.
ONSET_THRESHOLD = 0.5
#: The paper's 0 % of ground contact time for its subjects: F_v falls to this fraction of BW.
PAPER_ZERO_PERCENT_BW = 0.95
#: Onsets closer than this (s) count as simultaneous in the proximal-to-distal check.
ORDER_TOLERANCE_S = 0.005
#: Uniaxial extensors from hip to ankle: the paper's proximal-to-distal order (GMAX, VAS, SOL).
UNIAXIAL_EXTENSORS_PROXIMAL_TO_DISTAL = ("GMAX", "VAS", "SOL")
JOINTS = ("ankle", "knee", "hip")

#: Published values (Pandy, Anderson & Hull 1992, Results and Figs. 5-8).
PAPER = {
    "source": "Pandy, Anderson & Hull (1992), Results and Figs. 5-8",
    "parameter_optimization_eq32": {
        "jump_height_m": 0.64, "liftoff_time_s": 1.03, "peak_vertical_grf_bw": 2.5,
        "peak_com_vertical_acceleration_ms2": 15.0, "peak_fore_aft_grf_bw_below": 0.5},
    "bang_bang_eq31": {
        "jump_height_m": 0.61, "liftoff_time_s": 0.87, "peak_vertical_grf_bw": 3.5,
        "peak_com_vertical_acceleration_ms2": 25.0, "peak_fore_aft_grf_bw_below": 0.5},
    "note": "jump height is the rise of the centre of mass; the model's lift-off time is "
            "measured from the static standing state",
}
SUBJECTS = {
    "source": "Pandy, Anderson & Hull (1992): five adult males, each subject's highest jump",
    "jump_height_m": [0.49, 0.60],
    "liftoff_time_s": [1.1, 1.3],
    "peak_vertical_grf_bw": [1.8, 3.2],
    "peak_com_vertical_acceleration_ms2_mean": 14.0,
    "peak_fore_aft_grf_bw_below": 0.5,
    "note": "the subjects' 0 % of ground contact time is where F_v drops to 95 % body weight",
}
PAPER_KEYS = {"nodal": "parameter_optimization_eq32", "bang_bang": "bang_bang_eq31"}


# --- the contact phase and the signals on it ---------------------------------------------------


def _states(model, traj: Trajectory) -> np.ndarray:
    """(N, nx) states in the model's order (a trajectory read from a file may order them so)."""
    if tuple(traj.state_names) == tuple(model.state_names):
        return np.asarray(traj.x, float)
    return np.column_stack([traj[n] for n in model.state_names])


def _grf_com(model, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GRF (N, 2) in N, COM position and velocity (N, 2) from the compiled twin."""
    n = x.shape[0]
    S = model.symbolic
    grf = np.asarray(S.grf.map(n)(x.T)).T
    pos, vel = (np.asarray(a).T for a in S.com.map(n)(x.T))
    return grf, pos, vel


def derived_signals(model, traj: Trajectory) -> dict[str, np.ndarray]:
    """Per-sample signals of a jump, by column name (each (N,), N = len(traj.t)).

    ``grf/fore_aft_N``, ``grf/vertical_N`` (Eq. 35), ``grf/fore_aft_bw``, ``grf/vertical_bw``;
    ``com/x_m``, ``com/z_m``, ``com/vx_ms``, ``com/vz_ms``, ``com/ax_ms2``, ``com/az_ms2``
    (acceleration = GRF / m − g), ``com/z_from_standing_m`` (z minus z at the first sample);
    ``angle/ankle_deg``, ``angle/knee_deg``, ``angle/hip_deg`` (Fig. 3 anatomical angles,
    180° = full extension); ``percent_contact`` (0 at the first sample, 100 at lift-off).
    The unit is in each name; these columns are written as they are (no degree conversion).
    """
    x = _states(model, traj)
    grf, pos, vel = _grf_com(model, x)
    bw, m, g = model.body_weight, model.total_mass, model.description.gravity
    acc = grf / m - np.array([0.0, g])
    q = x[:, model.slices["q"]]
    ang = np.degrees(model.anatomical_angles(q))
    t = np.asarray(traj.t, float)
    t_lo = liftoff_time(traj)
    span = t_lo - t[0]
    pct = 100.0 * (t - t[0]) / span if span > 0 else np.zeros_like(t)
    return {
        "grf/fore_aft_N": grf[:, 0], "grf/vertical_N": grf[:, 1],
        "grf/fore_aft_bw": grf[:, 0] / bw, "grf/vertical_bw": grf[:, 1] / bw,
        "com/x_m": pos[:, 0], "com/z_m": pos[:, 1],
        "com/vx_ms": vel[:, 0], "com/vz_ms": vel[:, 1],
        "com/ax_ms2": acc[:, 0], "com/az_ms2": acc[:, 1],
        "com/z_from_standing_m": pos[:, 1] - pos[0, 1],
        **{f"angle/{j}_deg": ang[:, i] for i, j in enumerate(JOINTS)},
        "percent_contact": pct,
    }


# --- pieces of the summary ---------------------------------------------------------------------


def heel_contact(model, traj: Trajectory) -> dict[str, Any]:
    """When the heel leaves and strikes the ground (the contact hinge angle crossing 0).

    The heel spring-damper acts while the contact (MTP) hinge angle is negative; a strike with
    the heel moving fast shows as a short spike in the ground force.
    """
    t = np.asarray(traj.t, float)
    q = np.asarray(traj[model.state_names[model.contact_index]], float)
    on = q < 0.0
    change = np.flatnonzero(on[1:] != on[:-1])
    lifts = [float(t[k + 1]) for k in change if on[k] and not on[k + 1]]
    strikes = [float(t[k + 1]) for k in change if not on[k] and on[k + 1]]
    return {"heel_on_ground_at_start": bool(on[0]), "heel_lifts_s": lifts,
            "heel_strikes_s": strikes, "heel_on_ground_at_liftoff": bool(on[-1])}


def muscle_onsets(model, traj: Trajectory, *, threshold: float = ONSET_THRESHOLD,
                  t_bottom: float | None = None) -> dict[str, Any]:
    """Onset times of excitation and activation per muscle, their order, and the extensor check.

    See the module doc for the definition. ``t_bottom`` (the lowest COM instant) adds each
    onset relative to it. ``uniaxial_extensors.proximal_to_distal`` is True when the onsets of
    GMAX ≤ VAS ≤ SOL (hip, knee, ankle), as the paper reports, each to within
    ``ORDER_TOLERANCE_S``; ``order_resolved`` is True when consecutive onsets are more than that
    apart (otherwise some of them are simultaneous and the order says little).
    """
    t = np.asarray(traj.t, float)
    out: dict[str, Any] = {"threshold": threshold,
                           "definition": "first time after t = 0 that the signal rises through "
                                         "the threshold (linear interpolation); 0 if it is "
                                         "already above at t = 0; null if it never reaches it"}
    for signal in ("excitation", "activation"):
        per: dict[str, Any] = {}
        for mname in model.muscle_names:
            y = np.asarray(traj[f"{signal}/{mname}"], float)
            on = upward_crossing(t, y, threshold)
            entry: dict[str, Any] = {
                "onset_s": on, "above_threshold_at_start": bool(y[0] >= threshold),
                "peak": float(y.max()), "at_liftoff": float(y[-1]),
                "above_threshold_from_onset_to_liftoff": bool(
                    on is not None and np.all(y[t >= on + 1e-12] >= threshold))}
            if t_bottom is not None and on is not None:
                entry["onset_relative_to_lowest_com_s"] = on - t_bottom
            per[mname] = entry
        timed = [(v["onset_s"], m) for m, v in per.items() if v["onset_s"] is not None]
        order = [m for _, m in sorted(timed, key=lambda p: p[0])]
        ext = [m for m in UNIAXIAL_EXTENSORS_PROXIMAL_TO_DISTAL if m in per]
        ons = [per[m]["onset_s"] for m in ext]
        ext_out: dict[str, Any] = {"proximal_to_distal_names": ext, "onsets_s": ons,
                                   "tolerance_s": ORDER_TOLERANCE_S, "proximal_to_distal": None,
                                   "order_resolved": None}
        if ons and all(o is not None for o in ons):
            d = np.diff(ons)
            ext_out.update({"onset_differences_s": d.tolist(),
                            "proximal_to_distal": bool(np.all(d >= -ORDER_TOLERANCE_S)),
                            "order_resolved": bool(np.all(np.abs(d) > ORDER_TOLERANCE_S))})
        out[signal] = {"muscles": per, "order": order,
                       "never_above_threshold": [m for m, v in per.items()
                                                 if v["onset_s"] is None],
                       "uniaxial_extensors": ext_out}
    return out


def _in_range(value: float, bounds: Sequence[float]) -> bool:
    return bool(bounds[0] <= value <= bounds[1])


def paper_comparison(s: Mapping[str, Any], kind: str) -> dict[str, Any]:
    """This jump's headline numbers next to the paper's (``kind`` "nodal"/"bang_bang")."""
    paper = PAPER[PAPER_KEYS[kind]]
    rows = {}
    for key in ("jump_height_m", "liftoff_time_s", "peak_vertical_grf_bw",
                "peak_com_vertical_acceleration_ms2"):
        row = {"this_model": s[key], "paper_model": paper[key]}
        if key in SUBJECTS:
            row["subjects_range"] = SUBJECTS[key]
            row["within_subjects_range"] = _in_range(s[key], SUBJECTS[key])
        rows[key] = row
    rows["peak_com_vertical_acceleration_ms2"]["subjects_mean"] = \
        SUBJECTS["peak_com_vertical_acceleration_ms2_mean"]
    rows["peak_fore_aft_grf_bw"] = {"this_model": s["peak_fore_aft_grf_bw"],
                                    "paper_and_subjects_below": 0.5,
                                    "below": bool(s["peak_fore_aft_grf_bw"] < 0.5)}
    return {"paper_solution": PAPER_KEYS[kind], "quantities": rows}


# --- the summary -------------------------------------------------------------------------------
#: What the summary's headline numbers mean (stored in every summary.json).
DEFINITIONS = {
    "jump_height_m": "z + zdot^2/(2 g) of the COM at lift-off (ballistic apex, Eq. 33) "
                     "minus the standing COM height",
    "objective_J_m": "the optimiser's J (Eq. 33): absolute COM apex height",
    "liftoff_time_s": "from the static standing state (t = 0) to F_v = 0 (Eq. 35)",
    "percent_of_ground_contact": "0 % = t = 0 (standing, static equilibrium, as the "
                                 "paper's model), 100 % = lift-off",
    "peak_fore_aft_grf_bw": "max |F_h| / body weight",
    "countermovement_depth_m": "standing COM height minus the lowest COM height",
}


def _com_block(t: np.ndarray, sig: dict, z0: float, apex: float, i_bottom: int,
               g: float) -> dict[str, float]:
    """The COM's heights, velocities and accelerations of the summary."""
    z, vz, az = sig["com/z_m"], sig["com/vz_ms"], sig["com/az_ms2"]
    return {"standing_height_m": z0, "liftoff_height_m": float(z[-1]),
            "liftoff_vertical_velocity_ms": float(vz[-1]), "apex_height_m": apex,
            "rise_during_flight_m": float(max(vz[-1], 0.0) ** 2 / (2.0 * g)),
            "lowest_height_m": float(z[i_bottom]), "time_of_lowest_s": float(t[i_bottom]),
            "lowest_at_percent_contact": float(sig["percent_contact"][i_bottom]),
            "peak_vertical_velocity_ms": float(vz.max()),
            "min_vertical_velocity_ms": float(vz.min()),
            "min_vertical_acceleration_ms2": float(az.min()),
            "time_of_peak_vertical_acceleration_s": float(t[int(np.argmax(az))]),
            "peak_vertical_acceleration_10ms_mean_ms2": moving_mean_peak(t, az, 0.010)}


def _ground_block(model, t: np.ndarray, sig: dict) -> dict[str, float]:
    """The ground reaction's peaks and values of the summary (in body weights)."""
    fv, fh = sig["grf/vertical_bw"], sig["grf/fore_aft_bw"]
    return {"body_weight_N": model.body_weight,
            "peak_vertical_N": float(sig["grf/vertical_N"].max()),
            "peak_vertical_bw_10ms_mean": moving_mean_peak(t, fv, 0.010),
            "time_of_peak_vertical_s": float(t[int(np.argmax(fv))]),
            "min_vertical_bw_during_contact": float(fv.min()),
            "vertical_bw_at_liftoff": float(fv[-1]),
            "fore_aft_bw_min": float(fh.min()), "fore_aft_bw_max": float(fh.max())}


def jump_summary(model, traj: Trajectory, *, solver: dict | None = None,
                 objective_J_m: float | None = None, standing_com_height: float | None = None,
                 kind: str = "nodal", onset_threshold: float = ONSET_THRESHOLD) -> dict[str, Any]:
    """Summarise a countermovement jump (see the module doc for every definition).

    Parameters
    ----------
    model : the Model the trajectory belongs to
    traj : the jump from the standing state (first sample) to lift-off
    solver : the optimiser's outcome (e.g. :func:`solver_info`), stored as ``solver``
    objective_J_m : the optimiser's J of Eq. 33 (m, absolute COM apex height, positive);
        compared with the trajectory's own z + ż²/2g at lift-off
    standing_com_height : m; default the COM height of the first sample
    kind : "nodal" (Eq. 32, parameter optimisation) or "bang_bang" (Eq. 31): which of the
        paper's solutions to compare with
    onset_threshold : for the muscle onsets
    """
    if kind not in PAPER_KEYS:
        raise ValueError(f"kind must be one of {sorted(PAPER_KEYS)}, got '{kind}'")
    ct = contact_phase(traj)
    t = np.asarray(ct.t, float)
    sig = derived_signals(model, ct)
    g = model.description.gravity
    z, vz = sig["com/z_m"], sig["com/vz_ms"]
    z0 = float(z[0]) if standing_com_height is None else float(standing_com_height)
    apex = float(z[-1] + max(vz[-1], 0.0) ** 2 / (2.0 * g))  # no rise when falling
    i_bottom = int(np.argmin(z))
    t_bottom = float(t[i_bottom])
    fv, fh = sig["grf/vertical_bw"], sig["grf/fore_aft_bw"]
    t95 = first_below(t, fv, PAPER_ZERO_PERCENT_BW)
    t_lo = float(t[-1])
    az = sig["com/az_ms2"]
    summary: dict[str, Any] = {
        "jump_height_m": apex - z0,
        "objective_J_m": objective_J_m,
        "liftoff_time_s": t_lo,
        "peak_vertical_grf_bw": float(fv.max()),
        "peak_fore_aft_grf_bw": float(np.abs(fh).max()),
        "peak_com_vertical_acceleration_ms2": float(az.max()),
        "countermovement_depth_m": z0 - float(z[i_bottom]),
        "kind": kind,
        "definitions": DEFINITIONS,
        "com": _com_block(t, sig, z0, apex, i_bottom, g),
        "ground_reaction": _ground_block(model, t, sig),
        "heel": heel_contact(model, ct),
        "paper_zero_percent": {
            "definition": f"first instant F_v <= {PAPER_ZERO_PERCENT_BW} body weight (the "
                          "paper's 0 % of ground contact for its subjects)",
            "time_s": t95,
            "at_percent_contact": None if t95 is None else 100.0 * (t95 - t[0]) / (t_lo - t[0]),
            "liftoff_time_from_it_s": None if t95 is None else t_lo - t95,
        },
        "joint_angles": joint_angle_ranges(t, {j: sig[f"angle/{j}_deg"] for j in JOINTS}),
        "muscle_onsets": muscle_onsets(model, ct, threshold=onset_threshold, t_bottom=t_bottom),
        "solver": solver,
        "model_files": model_files(model),
        "samples": len(t),
        "paper": PAPER,
        "subjects": SUBJECTS,
    }
    if objective_J_m is not None:
        diff = float(objective_J_m) - apex
        summary["objective_minus_trajectory_apex_m"] = diff
        summary["jump_height_from_objective_m"] = float(objective_J_m) - z0
        if abs(diff) > 5e-3:
            log.warning("the optimiser's J = %.4f m differs from the trajectory's apex %.4f m by "
                        "%.1f mm", objective_J_m, apex, 1e3 * diff)
    summary["comparison_with_paper"] = paper_comparison(summary, kind)
    for key in ("jump_height_m", "liftoff_time_s", "peak_vertical_grf_bw"):
        if not math.isfinite(summary[key]):
            log.warning("jump summary: %s is not finite", key)
    return summary
