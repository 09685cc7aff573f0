"""Isometric torque–angle curves (paper Fig. 3) and strength calibration (Fig. 4 procedure).

Definitions (assets/README.md §5; Pandy, Anderson & Hull 1992, 'Musculotendon Properties'):

* **Curves.** Per leg (no bilateral factor). For one joint (ankle, knee or hip) the joint's
  extensor group is fully active (a = 1) and every other muscle is at a = 0; each tendon force
  is the static fibre–tendon equilibrium of Eq. 30 (v_MT = 0, dF_T/dt = 0, hence f_V = 1:
  :func:`~musclesim.model.musculotendon.isometric_tendon_force`). The joint swept varies, the
  other joints stay at the reference pose q = 0 (knee straight, hip 0, ankle 0, foot flat).
  *Total* torque is the extensor group's torque at a = 1, *passive* is the same group's torque at
  a = 0 at the same angle, and *active* = total − passive (the Fig. 3 caption: "due to active
  muscle only"). Muscles outside the group do not enter the torque, whatever their activation.
* **Extensor torque.** The generalised force of a muscle on joint j is r_ij F_i with
  r = −∂l_MT/∂q (Eq. 29's muscle term, assets/README.md §1). The extensor torque is that force
  times the sign of extension in q: ankle −1 (plantarflexion is −q_ankle), knee +1 (extension
  is +q_knee), hip −1 (extension is −q_hip). An extensor of j is a muscle whose moment arm at
  the reference pose has that sign; for the default model this gives SOL + GAS + OPF (ankle),
  VAS + RF (knee), GMAX + HAMS (hip), the groups of assets/README.md §5.
* **Angles.** Curves are tabulated in the clinical angles of assets/README.md §5/§8c: ankle
  dorsiflexion (= q_ankle), knee flexion (= −q_knee) and hip flexion (= q_hip), in degrees.
* **Peak.** The peak active torque is searched over ankle −40..40°, knee 0..120°, hip
  −10..110° (§5): a 1° grid locates the best bracket, a bounded scalar search (Brent) refines it.
* **Calibration.** Because k_T = F0/(strain lTs), the isometric equilibrium in F_T/F0 does not
  depend on F0, so a group's torque scales exactly with a common factor on its F0 (§5).
  ``procedure="per_joint"`` scales each group by target/nominal peak of its joint;
  ``procedure="paper"`` scales every extensor by the knee factor (the paper: "scale all knee
  extensors uniformly to the target knee torque, then apply the same increase to all ankle and
  hip extensors"). Muscles in no group (TA) keep their nominal F0. The scaled F0 are **rounded
  to 1 N**, as the reference data set does, and the reported peaks are those of the rounded set.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.optimize import minimize_scalar

from .musculotendon import MuscleParameters, isometric_tendon_force

JOINTS: tuple[str, ...] = ("ankle", "knee", "hip")

EXTENSION_SIGN: dict[str, float] = {"ankle": -1.0, "knee": 1.0, "hip": -1.0}
"""Sign of extension in the joint coordinate q (assets/README.md §1): plantarflexion is
−q_ankle, knee extension +q_knee, hip extension −q_hip."""

CLINICAL_SIGN: dict[str, float] = {"ankle": 1.0, "knee": -1.0, "hip": 1.0}
"""q_joint = CLINICAL_SIGN · clinical angle (ankle dorsiflexion, knee flexion, hip flexion)."""

DEFAULT_GROUPS: dict[str, tuple[str, ...]] = {
    "ankle": ("SOL", "GAS", "OPF"),
    "knee": ("VAS", "RF"),
    "hip": ("GMAX", "HAMS"),
}
"""Extensor groups of the default model (assets/README.md §5)."""

SEARCH_RANGE_DEG: dict[str, tuple[float, float]] = {
    "ankle": (-40.0, 40.0),
    "knee": (0.0, 120.0),
    "hip": (-10.0, 110.0),
}
"""Peak search ranges in clinical degrees (assets/README.md §5)."""

DEFAULT_TARGETS: dict[str, float] = {"ankle": 390.0, "knee": 300.0, "hip": 330.0}
"""Peak isometric extensor torques of the paper's model (Fig. 3), N m, taken per leg (§5)."""

F0_ROUNDING = 1.0
"""Calibrated F0 are rounded to this many newtons (the reference rounds to 1 N, §5)."""


@dataclass(frozen=True)
class TorqueAngleCurve:
    """Isometric extensor torque of one joint over an angle grid, per leg.

    Attributes
    ----------
    joint : "ankle", "knee" or "hip"
    muscles : names of the extensor group (a = 1 for "total", a = 0 for "passive")
    angle_deg : (n,) clinical angle (ankle dorsiflexion, knee flexion, hip flexion), deg
    q : (n, nq) joint configurations, rad
    total, passive, active : (n,) extensor torque, N m; active = total − passive
    tendon_force : (n, k) tendon forces of the group at a = 1, N
    passive_tendon_force : (n, k) tendon forces of the group at a = 0, N
    """

    joint: str
    muscles: tuple[str, ...]
    angle_deg: np.ndarray
    q: np.ndarray
    total: np.ndarray
    passive: np.ndarray
    active: np.ndarray
    tendon_force: np.ndarray
    passive_tendon_force: np.ndarray

    def force(self, muscle: str) -> np.ndarray:
        """Tendon force of one group muscle at a = 1 over the grid, N."""
        return self.tendon_force[:, self.muscles.index(muscle)]


@dataclass(frozen=True)
class Peak:
    """Peak active isometric extensor torque of a joint (per leg)."""

    joint: str
    angle_deg: float
    torque: float

    @property
    def angle(self) -> float:
        """Clinical angle at the peak, rad."""
        return float(np.deg2rad(self.angle_deg))


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate_strength`.

    Attributes
    ----------
    procedure : "per_joint" or "paper"
    F0 : (n_muscles,) calibrated peak isometric forces, N, rounded to :data:`F0_ROUNDING`
    F0_nominal : (n_muscles,) the starting forces, N
    factors : scale factor applied to each joint's extensor group (before rounding)
    nominal_peaks : peaks of the nominal set
    peaks : peaks of the calibrated (rounded) set
    groups : the extensor groups used
    muscle_names : names, in model order
    """

    procedure: str
    F0: np.ndarray
    F0_nominal: np.ndarray
    factors: dict[str, float]
    nominal_peaks: dict[str, Peak]
    peaks: dict[str, Peak]
    groups: dict[str, tuple[str, ...]]
    muscle_names: tuple[str, ...] = field(default=())

    def F0_by_name(self) -> dict[str, float]:
        """Calibrated F0 keyed by muscle name, N."""
        return {n: float(f) for n, f in zip(self.muscle_names, self.F0, strict=True)}


# --- helpers ------------------------------------------------------------------------------
def _subset(p: MuscleParameters, idx: Sequence[int]) -> MuscleParameters:
    idx = list(idx)
    return MuscleParameters(names=tuple(p.names[i] for i in idx), F0=p.F0[idx], lM0=p.lM0[idx],
                            lTs=p.lTs[idx], alpha0=p.alpha0[idx], vmax=p.vmax[idx],
                            tendon_strain=p.tendon_strain[idx])


def _check_joint(joint: str) -> None:
    if joint not in JOINTS:
        raise ValueError(f"unknown joint '{joint}'; valid: {', '.join(JOINTS)}")


def extensor_groups(model, tol: float = 1e-9) -> dict[str, tuple[str, ...]]:
    """Extensor group of each joint from the moment-arm signs at the reference pose q = 0.

    Muscle i is an extensor of joint j if EXTENSION_SIGN[j] · r_ij > tol (r = −∂l_MT/∂q), i.e.
    if its tension produces an extensor torque at j (assets/README.md §1 sign conventions).
    """
    r = model.moment_arms(np.zeros(model.nq))
    out = {}
    for joint in JOINTS:
        j = model.joint_index[joint]
        out[joint] = tuple(n for n, rij in zip(model.muscle_names, r[:, j], strict=True)
                           if EXTENSION_SIGN[joint] * rij > tol)
    return out


def joint_configuration(model, joint: str, angle_deg: float | np.ndarray,
                        reference_q: np.ndarray | None = None) -> np.ndarray:
    """Configurations (..., nq) with ``joint`` at the clinical angle(s), the rest at reference_q."""
    _check_joint(joint)
    ang = np.atleast_1d(np.asarray(angle_deg, float))
    q0 = np.zeros(model.nq) if reference_q is None else np.asarray(reference_q, float)
    q = np.tile(q0, (ang.size, 1))
    q[:, model.joint_index[joint]] = CLINICAL_SIGN[joint] * np.deg2rad(ang)
    return q


def isometric_extensor_torque(model, joint: str, q: np.ndarray, muscles: Sequence[str],
                              activation: float = 1.0) -> tuple[float, np.ndarray]:
    """Extensor torque (N m, per leg) of ``muscles`` at ``joint`` and their tendon forces (N).

    The muscles are at activation ``activation`` in static equilibrium (Eq. 30 with v_MT = 0,
    dF_T/dt = 0) at configuration q; torque = EXTENSION_SIGN · Σᵢ r_ij F_i (Eq. 29's muscle term
    for one leg).
    """
    _check_joint(joint)
    idx = [model.muscle_names.index(m) for m in muscles]
    p = _subset(model.muscles, idx)
    kin = model.paths.kinematics(np.asarray(q, float))
    F = isometric_tendon_force(kin.length[idx], np.full(len(idx), float(activation)), p)
    j = model.joint_index[joint]
    tau = EXTENSION_SIGN[joint] * float(kin.moment_arms[idx, j] @ F)
    return tau, F


def torque_angle_curve(model, joint: str, angles_deg: Sequence[float] | np.ndarray, *,
                       muscles: Sequence[str] | None = None,
                       reference_q: np.ndarray | None = None) -> TorqueAngleCurve:
    """Isometric torque–angle curve of a joint's extensors (Fig. 3; assets/README.md §5, §8c).

    Parameters
    ----------
    model : Model
    joint : "ankle", "knee" or "hip"
    angles_deg : clinical angles (ankle dorsiflexion, knee flexion, hip flexion), deg
    muscles : the extensor group; default from :func:`extensor_groups`
    reference_q : pose of the other joints (default q = 0, assets/README.md §5)
    """
    _check_joint(joint)
    group = tuple(extensor_groups(model)[joint] if muscles is None else muscles)
    angles = np.atleast_1d(np.asarray(angles_deg, float))
    qs = joint_configuration(model, joint, angles, reference_q)
    tot, pas, Ft, Fp = [], [], [], []
    for q in qs:
        t1, f1 = isometric_extensor_torque(model, joint, q, group, 1.0)
        t0, f0 = isometric_extensor_torque(model, joint, q, group, 0.0)
        tot.append(t1)
        pas.append(t0)
        Ft.append(f1)
        Fp.append(f0)
    total, passive = np.array(tot), np.array(pas)
    return TorqueAngleCurve(joint=joint, muscles=group, angle_deg=angles, q=qs, total=total,
                            passive=passive, active=total - passive,
                            tendon_force=np.array(Ft), passive_tendon_force=np.array(Fp))


def active_torque(model, joint: str, angle_deg: float, muscles: Sequence[str],
                  reference_q: np.ndarray | None = None) -> float:
    """Active isometric extensor torque (total − passive), N m per leg, at one clinical angle."""
    q = joint_configuration(model, joint, angle_deg, reference_q)[0]
    return (isometric_extensor_torque(model, joint, q, muscles, 1.0)[0]
            - isometric_extensor_torque(model, joint, q, muscles, 0.0)[0])


def peak_active_torque(model, joint: str, *, muscles: Sequence[str] | None = None,
                       bounds_deg: tuple[float, float] | None = None,
                       reference_q: np.ndarray | None = None, grid_step_deg: float = 1.0,
                       xatol_deg: float = 1e-6) -> Peak:
    """Peak active isometric extensor torque of a joint over its §5 search range.

    A grid (``grid_step_deg``) finds the best sample; a bounded Brent search on the two grid
    cells around it refines the maximum to ``xatol_deg``.
    """
    _check_joint(joint)
    group = tuple(extensor_groups(model)[joint] if muscles is None else muscles)
    lo, hi = SEARCH_RANGE_DEG[joint] if bounds_deg is None else bounds_deg
    grid = np.linspace(lo, hi, max(3, int(round((hi - lo) / grid_step_deg)) + 1))

    def f(ang: float) -> float:
        return active_torque(model, joint, ang, group, reference_q)

    vals = np.array([f(a) for a in grid])
    k = int(np.argmax(vals))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(lambda ang: -f(ang), bounds=(a, b), method="bounded",
                          options={"xatol": xatol_deg})
    best_ang, best = (float(res.x), float(-res.fun))
    if vals[k] > best:  # the maximum sits on the range boundary
        best_ang, best = float(grid[k]), float(vals[k])
    return Peak(joint=joint, angle_deg=best_ang, torque=best)


def calibrate_strength(model, targets: Mapping[str, float] | None = None,
                       procedure: Literal["per_joint", "paper"] = "per_joint", *,
                       groups: Mapping[str, Sequence[str]] | None = None,
                       F0_nominal: np.ndarray | None = None,
                       rounding: float = F0_ROUNDING) -> Calibration:
    """Scale F0 so that the peak active extensor torques reach ``targets`` (Fig. 4 procedure).

    Parameters
    ----------
    model : Model (its path geometry and muscle parameters other than F0 are used)
    targets : peak active torque per joint, N m per leg; default 390/300/330 (§5)
    procedure : "per_joint" (each group to its own target: the recommended set of
        assets/README.md §3/§5) or "paper" (the knee factor applied to all extensors)
    groups : extensor groups; default from :func:`extensor_groups`
    F0_nominal : starting F0 (N); default the muscle table's ``max_isometric_force_nominal_N``
        column (``model.description.muscles[i].F0_nominal``)
    rounding : the scaled F0 are rounded to this many newtons (1 N, as the reference does);
        0 disables rounding

    Returns
    -------
    Calibration with the rounded F0 and the peaks of the nominal and of the rounded set.
    """
    targets = dict(DEFAULT_TARGETS if targets is None else targets)
    if procedure not in ("per_joint", "paper"):
        raise ValueError(f"unknown procedure '{procedure}'; valid: per_joint, paper")
    for j in targets:
        _check_joint(j)
    if procedure == "paper" and "knee" not in targets:
        raise ValueError("the paper procedure scales to the knee target; give targets['knee']")
    grp = {j: tuple(g) for j, g in (extensor_groups(model) if groups is None
                                     else groups).items()}
    names = model.muscle_names
    if F0_nominal is None:
        rows = model.description.muscles
        missing = [r.name for r in rows if r.F0_nominal is None]
        if missing:
            raise ValueError(f"no nominal F0 for {', '.join(missing)}: the muscle table needs "
                             "the column max_isometric_force_nominal_N (or pass F0_nominal)")
        F0_nominal = np.array([r.F0_nominal for r in rows], float)
    F0_nominal = np.asarray(F0_nominal, float)
    nominal = model.with_muscle_forces(F0_nominal)
    nominal_peaks = {j: peak_active_torque(nominal, j, muscles=grp[j]) for j in targets}

    if procedure == "per_joint":
        factors = {j: targets[j] / nominal_peaks[j].torque for j in targets}
    else:
        kf = targets["knee"] / nominal_peaks["knee"].torque
        factors = {j: kf for j in grp}
    scale = np.ones(len(names))
    for j, fac in factors.items():
        for m in grp[j]:
            i = names.index(m)
            if scale[i] != 1.0 and scale[i] != fac:
                raise ValueError(f"muscle {m} is in more than one extensor group with different "
                                 "factors; give disjoint groups")
            scale[i] = fac
    F0 = F0_nominal * scale
    if rounding > 0:
        F0 = np.round(F0 / rounding) * rounding
    calibrated = model.with_muscle_forces(F0)
    peaks = {j: peak_active_torque(calibrated, j, muscles=grp[j]) for j in grp}
    return Calibration(procedure=procedure, F0=F0, F0_nominal=F0_nominal, factors=factors,
                       nominal_peaks=nominal_peaks, peaks=peaks, groups=grp, muscle_names=names)
