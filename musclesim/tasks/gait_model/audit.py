"""The physical-validity audit of a gait10dof18musc motion (:func:`audit_motion`), in the
checks of :mod:`musclesim.audit` (``Check``, ``Audit``):

* ``joint_range/<coordinate>``: every sample inside :data:`~.model.ANATOMICAL_RANGES`;
* ``friction/<sphere>`` and ``friction_excess/<sphere>``: the tangential force against the
  static friction coefficient times the normal force, where the sphere carries >= 5 % BW, and
  the velocity change an excess would buy (:func:`musclesim.audit.friction_checks`); the law
  itself keeps below mu_s at slip speeds under the transition speed, but its viscous part can
  exceed it at a fast slip;
* ``contact_pull``: the normal force is never below -0.5 % BW (the smooth law's
  Hunt-Crossley switch allows a small pull in a fast separation, module doc of
  :mod:`musclesim.model.contact_sphere`);
* ``fibre_length/<muscle>``: l_M/l_M0 in :data:`musclesim.model.limits.FIBRE_LENGTH_RANGE`;
* ``interval_defects`` (with ``intervals``): from every mesh node, the model integrated by
  Radau to the next node lands within :data:`musclesim.audit.INTERVAL_ANGLE_TOL` of every
  coordinate and within 0.05 of every activation;
* ``static_residual_end`` (with ``at_rest=True``): the generalised-force residual at rest of the
  last state, |h(q, 0) - tau(q, 0, a)| <= 1 N (m) on every coordinate without an actuator,
  and on an actuated one the control that would zero it within the actuator's bounds: the
  model can hold its final posture with e = a.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...audit import (
    INTERVAL_ANGLE_TOL,
    Audit,
    Check,
    friction_checks,
    range_check,
    sample_durations,
)
from ...exchange.osim_system import OsimSystem
from ...model.limits import FIBRE_LENGTH_RANGE
from ...trajectory import Trajectory
from .model import ANATOMICAL_RANGES

PULL_TOL_BW = 0.005
RESIDUAL_TOL = 1.0  # N or N m
ACTIVATION_DEFECT_TOL = 0.05


def audit_motion(system: OsimSystem, traj: Trajectory, *, intervals: dict | None = None,
                 at_rest: bool = False) -> Audit:
    """The checks of the module doc on ``traj`` (states of ``system``)."""
    t = np.asarray(traj.t, float)
    dt = sample_durations(t)
    X = np.column_stack([traj[n] for n in system.state_names])
    U = np.column_stack([traj[n] for n in system.control_names])
    extras = system.extras(X, U)
    checks: list[Check] = []
    for c, (lo, hi) in ANATOMICAL_RANGES.items():
        checks.append(range_check(f"joint_range/{c}", t, dt, traj[f"q/{c}"], lo, hi, "rad",
                                  1e-6))
    bw = system.weight
    g = float(np.linalg.norm(system.skeleton.gravity))
    low = np.inf
    for contact in system.contacts:
        F = np.column_stack([extras[f"contact/{contact.name}/F{a}"] for a in "xyz"])
        n = np.asarray(contact.plane.normal, float)
        fn = F @ n
        ft = np.linalg.norm(F - fn[:, None] * n[None, :], axis=1)
        for ch in friction_checks(t, ft / bw, fn / bw, contact.sphere.static_friction, g):
            ch.name = f"{ch.name}/{contact.sphere.name}"
            checks.append(ch)
        low = min(low, float(fn.min()) / bw)
    if system.contacts:
        checks.append(Check("contact_pull", low, -PULL_TOL_BW, "BW",
                            "fail" if low < -PULL_TOL_BW else "pass",
                            note="smallest normal force of any sphere"))
    lo, hi = FIBRE_LENGTH_RANGE
    for m in system.muscle_names:
        checks.append(range_check(f"fibre_length/{m}", t, dt, extras[f"fiber_length/{m}"],
                                  lo, hi, "lM0", 0.0))
    if intervals is not None:
        worst = intervals["worst_q"]
        checks.append(Check("interval_defects", intervals["max_q"], INTERVAL_ANGLE_TOL, "rad",
                            "fail" if intervals["max_q"] > INTERVAL_ANGLE_TOL else "pass",
                            where_s=worst["t"],
                            note=f"largest coordinate defect ({worst['state']}) over "
                                 f"{intervals['intervals']} intervals; speeds "
                                 f"{intervals['max_qdot']:.3g}, activations "
                                 f"{intervals['max_activation']:.3g}"))
        checks.append(Check("interval_defects/activation", intervals["max_activation"],
                            ACTIVATION_DEFECT_TOL, "",
                            "fail" if intervals["max_activation"] > ACTIVATION_DEFECT_TOL
                            else "pass", where_s=intervals["worst_activation"]["t"]))
    if at_rest:
        r = system.outputs(X[-1], U[-1])["residual"]
        coords = system.coordinate_names
        nm = len(system.muscles)
        held = np.ones(len(r), bool)
        notes = []
        for j, act in enumerate(system.actuators):
            k = coords.index(act.coordinate)
            held[k] = False
            need = float(U[-1, nm + j] + r[k] / act.optimal_force)
            inside = act.min_control <= need <= act.max_control
            notes.append(f"{act.control_name} needs {need:.3g} "
                         f"({'within' if inside else 'OUTSIDE'} its bounds)")
            if not inside:
                held[k] = True
        rr = np.where(held, np.abs(r), 0.0)
        k = int(np.argmax(rr))
        checks.append(Check("static_residual_end", float(rr.max()), RESIDUAL_TOL,
                            "N or N m", "fail" if rr.max() > RESIDUAL_TOL else "pass",
                            where_s=float(t[-1]),
                            note=f"largest at {coords[k]}; " + "; ".join(notes)))
    return Audit(checks)


def motion_measures(system: OsimSystem, traj: Trajectory) -> dict[str, Any]:
    """Peaks a reader compares with a squat: pelvis drop, joint angles (deg), vertical force
    per foot (BW), peak activation per muscle."""
    X = np.column_stack([traj[n] for n in system.state_names])
    U = np.column_stack([traj[n] for n in system.control_names])
    extras = system.extras(X, U)
    bw = system.weight
    out: dict[str, Any] = {
        "pelvis_drop_m": float(traj["q/pelvis_ty"][0] - traj["q/pelvis_ty"].min()),
        "pelvis_forward_m": float(traj["q/pelvis_tx"][-1] - traj["q/pelvis_tx"][0]),
        "com_drop_m": float(extras["com/y"][0] - extras["com/y"].min()),
    }
    for c in system.coordinate_names:
        if c.startswith("pelvis_t") and c != "pelvis_tilt":
            continue
        q = np.degrees(traj[f"q/{c}"])
        out[f"range_deg/{c}"] = [float(q.min()), float(q.max())]
    for side in "rl":
        fy = sum(extras[f"contact/{c.name}/Fy"] for c in system.contacts
                 if c.sphere.frame.endswith(f"_{side}"))
        out[f"vertical_force_bw/{side}"] = [float(np.min(fy) / bw), float(np.max(fy) / bw)]
    for m in system.muscle_names:
        out[f"peak_activation/{m}"] = float(traj[f"activation/{m}"].max())
    return out
