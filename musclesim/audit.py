"""The physical-validity audit of a motion: is this something a person could do?

An optimiser finds every hole a model leaves open, and an integrator check (Radau) cannot see a
motion that is integrated accurately but impossible. :func:`audit` looks at a solution the way a
biomechanist would and returns named checks, each with its value, its limit and pass/fail:

* ``joint_range/<joint>``: every joint angle inside the URDF's range (the model's q convention,
  :attr:`musclesim.model.model.Model.joint_ranges`), from the first sample to lift-off;
* ``friction``: the friction coefficient the motion needs, max |F_h| / F_v over the contact
  samples with F_v ≥ :data:`FRICTION_MIN_FV_BW`, against the model's μ; and
  ``friction_excess``: the fore-aft velocity change the ground could not have supplied,
  ∫ max(|F_h| − μ F_v, 0) dt / m over the whole contact, against :data:`FRICTION_EXCESS_MS`.
  Near lift-off F_v → 0 and the ratio is 0/0; there the excess says whether the last
  milliseconds needed more friction than μ for long enough to matter (where the peak excess
  was and how long it lasted are reported too);
* ``vertical_force_nonnegative``: F_v ≥ 0 before lift-off (the ground cannot pull);
* ``toe_force_nonnegative``: the toe hinge's share, F_v less the heel spring's force
  (:meth:`musclesim.model.model.Model.heel_force`), ≥ 0 before lift-off within
  :data:`TOE_TOL_BW`: the toe is a pin that would hold a pull, a foot cannot (seen: the
  shipped jumps of before pulled the toe down with 0.47 BW for ~0.1 s to start the
  countermovement);
* ``fore_aft_at_liftoff``: |F_h| ≤ :data:`LIFTOFF_FH_BW` in the lift-off state (F_v = 0 there);
* ``heel_penetration``: depth of the heel point below the floor, against the depth at the
  contact hinge's lower range end;
* ``heel_landing`` (status ``info``): the fastest landing of the heel after it left the floor
  and the force peaks in the 20 ms after it (a heel tap buys an impulse with an impact);
* ``fibre_length/<muscle>``: normalised fibre length lM/lM0 inside :data:`FIBRE_LENGTH_RANGE`;
* ``fibre_velocity/<muscle>``: |vM| ≤ vmax (normalised |ṽ| ≤ 1);
* ``guard/fibre_velocity_clip``, ``guard/fibre_projection``: the numerical guards of Eq. 30
  (:mod:`musclesim.model.musculotendon`) never entered, with where and for how long they were;
  ``guard/slack_tendon``: reported (status ``info``): a slack tendon is physical (it transmits
  nothing), but the muscle code clips the force rate there;
* ``radau``: the Radau re-simulation of the same controls agrees within 5 mm of jump height;
  or, for a motion that is unstable open-loop (a collocation optimum balancing on the toe
  hinge falls over in any whole-motion re-simulation), ``interval_defects``: from every mesh
  node the exact model integrated by Radau to the next node lands within
  :data:`INTERVAL_COM_TOL_M` of COM height and :data:`INTERVAL_ANGLE_TOL` of every joint
  angle (:func:`musclesim.integrate.reference.interval_defects`); the audit says which it used.

* with a seat (``model.seat``): ``seat_penetration`` (the deepest seat point below the seat
  surface, against :data:`SEAT_BAND_M`), ``seat_friction`` (|F_x|/F_z of a loaded seat point
  against the seat's μ) and ``seat_off`` (info: when the seat's force falls away for good).

A jump ends at lift-off (``ends="liftoff"``: the ground checks stop before the last sample and
the lift-off state's fore-aft force is checked); a motion that ends standing (``ends="stance"``,
rising from a chair) keeps every sample in contact and has no lift-off check.

The same quantities are the path constraints of every optimal-control problem built from a
model (:mod:`musclesim.model.limits`); there they are imposed on ranges shrunk by a small
margin, here they are checked against the plain limits.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .model.limits import FIBRE_LENGTH_RANGE
from .model.musculotendon import fibre_diagnostics

#: Friction ratios are taken where F_v ≥ this (BW); below it the excess check covers them.
FRICTION_MIN_FV_BW = 0.05
#: |F_h| allowed at lift-off (BW): F_v = 0 there, so friction allows no fore-aft force; the
#: ratio check above cannot see it (0/0). *Our choice*: 0.01 BW.
LIFTOFF_FH_BW = 0.01
#: Limit of the friction excess (m/s): a fore-aft velocity change below 0.2 % of a take-off
#: speed of 2.5 m/s, under what a force plate resolves. *Our choice*.
FRICTION_EXCESS_MS = 0.005
#: The heel counts as off the floor above this height (m): the heel spring acts below zero
#: (standing deflects it 0.5 mm below); seen: a 0.77 mm hop of the heel landed with a 3.2 BW
#: spike. *Our choice*: 0.1 mm, above round-off of the crossing.
HEEL_UP_M = 1e-4
#: How long after a heel landing its force peak is looked for (s).
HEEL_LANDING_WINDOW_S = 0.02
#: Tolerances of the comparisons: round-off of the interpolated lift-off state only.
ANGLE_TOL = 1e-9  # rad
FORCE_TOL_BW = 1e-6
#: The toe's pull tolerated (BW): the integral path constraint (Eqs. 12-15) admits a small
#: violation, ∫ max(g, 0)² dt ≤ ε; 0.01 BW is what the lift-off fore-aft check allows. *Ours*.
TOE_TOL_BW = 0.01
RADAU_TOL_M = 0.005
#: How a motion may end (:func:`audit`).
ENDS = ("liftoff", "stance")
#: How far a seat contact point may sink below the seat surface (m): the static sinking under
#: the whole body weight shared by the points is a few mm (assets/README.md §11). *Ours*.
SEAT_BAND_M = 0.02
#: The seat counts as left once its force stays below this (BW).
SEAT_OFF_BW = 0.01
#: Limits of the interval-wise verification (per mesh interval, exact model from the node's
#: state): 1 mm of COM height and 0.005 rad (0.3 deg) of any joint angle. *Our choice*: a
#: fifth of the whole-motion check's 5 mm, for one interval of ~10 ms.
INTERVAL_COM_TOL_M = 0.001
INTERVAL_ANGLE_TOL = 0.005


@dataclass
class Check:
    """One named check: ``value`` against ``limit`` (numbers or [low, high]), ``status``
    "pass", "fail", "info" (reported, never fails) or "skip" (not applicable, ``note`` says
    why); ``where_s``: the time of the worst sample; ``duration_s``: time spent outside."""

    name: str
    value: Any
    limit: Any
    unit: str
    status: str
    where_s: float | None = None
    duration_s: float | None = None
    note: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "fail"


@dataclass
class Audit:
    """The checks of one solution; ``passed`` when none failed."""

    checks: list[Check] = field(default_factory=list)
    #: the optimiser's path-constraint rows (ranges shrunk, μ reduced: musclesim.model.limits)
    #: along the motion: row name -> {"integral": 900 ∫ max(g, 0)² dt (the Eqs. 12–15 measure),
    #: "max_g": the largest value of g (rad or BW; > 0: violated, near 0: active)}
    constraints: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def active(self) -> list[str]:
        """Rows that reach their bound (max g > −1e-3) or contribute to the integral."""
        return [n for n, v in self.constraints.items()
                if v["max_g"] > -1e-3 or v["integral"] > 0.0]

    @property
    def passed(self) -> bool:
        return not any(c.failed for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if c.failed]

    def __getitem__(self, name: str) -> Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check '{name}'; checks: {', '.join(c.name for c in self.checks)}")

    def to_dict(self) -> dict[str, Any]:
        """The ``audit`` block of ``summary.json``."""
        return {"passed": self.passed, "failed": [c.name for c in self.failures],
                "checks": [asdict(c) for c in self.checks],
                "path_constraints": self.constraints, "active_path_constraints": self.active}

    def table(self) -> str:
        """A plain-text table of the checks (angles in degrees)."""
        rows = [("check", "value", "limit", "status")]
        for c in self.checks:
            rows.append((c.name, _fmt(c.value, c.unit), _fmt(c.limit, c.unit),
                         c.status.upper() + (f" at {c.where_s:.3f} s" if c.failed and
                                             c.where_s is not None else "")))
        w = [max(len(r[i]) for r in rows) for i in range(4)]
        lines = ["  ".join(v.ljust(w[i]) for i, v in enumerate(r)).rstrip() for r in rows]
        lines.insert(1, "-" * len(lines[0]))
        verdict = "audit: PASSED" if self.passed else \
            "audit: FAILED (" + ", ".join(c.name for c in self.failures) + ")"
        act = ", ".join(f"{n} (max g = {self.constraints[n]['max_g']:.2g}, integral "
                        f"{self.constraints[n]['integral']:.2g})" for n in self.active)
        return "\n".join([*lines, verdict, f"active path constraints: {act or 'none'}"])


def _fmt(v: Any, unit: str) -> str:
    if v is None:
        return "-"
    scale, u = (180.0 / math.pi, "deg") if unit == "rad" else (1.0, unit)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(f"{scale * x:.4g}" for x in v) + f"] {u}"
    return f"{scale * v:.4g} {u}"


def sample_durations(t: np.ndarray) -> np.ndarray:
    """Time each sample stands for (half the intervals on either side)."""
    if t.size < 2:
        return np.zeros_like(t)
    d = np.diff(t)
    return 0.5 * (np.r_[0.0, d] + np.r_[d, 0.0])


def range_check(name: str, t, dt, values, lo, hi, unit: str, tol: float,
                note: str = "") -> Check:
    """A range check of a sampled signal: value = [min, max], limit = [lo, hi]."""
    below, above = values < lo - tol, values > hi + tol
    bad = below | above
    excess = np.maximum(lo - values, values - hi)
    k = int(np.argmax(excess))
    return Check(name, [float(values.min()), float(values.max())], [float(lo), float(hi)], unit,
                 "fail" if bad.any() else "pass", where_s=float(t[k]),
                 duration_s=float(dt[bad].sum()), note=note)


def _guard(name: str, t, dt, mask: np.ndarray, muscles, *, info: bool = False,
           note: str = "") -> Check:
    """A guard check: value = time inside (s, summed over muscles), and which muscles when."""
    per = []
    for i, m in enumerate(muscles):
        on = mask[:, i]
        if on.any():
            per.append(f"{m}: from {t[on][0]:.3f} s for {dt[on].sum() * 1e3:.1f} ms")
    total = float(sum(dt[mask[:, i]].sum() for i in range(mask.shape[1])))
    status = "info" if info else ("fail" if mask.any() else "pass")
    where = float(t[np.flatnonzero(mask.any(axis=1))[0]]) if mask.any() else None
    text = "; ".join(per) if per else "never entered"
    return Check(name, total, 0.0, "s", status, where_s=where, duration_s=total,
                 note=f"{text}{'. ' + note if note else ''}")


def friction_checks(t: np.ndarray, fh: np.ndarray, fv: np.ndarray, mu: float,
                    gravity: float) -> list[Check]:
    """``friction`` and ``friction_excess`` (module doc) of fore-aft and vertical ground forces
    ``fh``, ``fv`` in body weights sampled at ``t``; ``gravity`` converts BW·s to m/s."""
    dt = sample_durations(t)
    loaded = fv >= FRICTION_MIN_FV_BW
    ratio = np.where(loaded, np.abs(fh) / np.maximum(fv, 1e-12), 0.0)
    k = int(np.argmax(ratio))
    ratio_check = Check("friction", float(ratio.max()), float(mu), "",
                        "fail" if ratio.max() > mu * (1 + 1e-9) else "pass", where_s=float(t[k]),
                        duration_s=float(dt[ratio > mu].sum()),
                        note=f"max |F_h|/F_v where F_v >= {FRICTION_MIN_FV_BW} BW")
    excess = np.abs(fh) - mu * np.maximum(fv, 0.0)  # BW
    k = int(np.argmax(excess))
    dv = float(np.sum(np.maximum(excess, 0.0) * dt) * gravity)  # m/s
    excess_check = Check("friction_excess", dv, FRICTION_EXCESS_MS, "m/s",
                         "fail" if dv > FRICTION_EXCESS_MS else "pass", where_s=float(t[k]),
                         duration_s=float(dt[excess > 0].sum()),
                         note=f"integral of max(|F_h| - mu F_v, 0) / m; peak excess "
                              f"{excess.max():.3g} BW")
    return [ratio_check, excess_check]


def audit(model, traj, *, radau: dict | None = None, intervals: dict | None = None,
          ends: str = "liftoff") -> Audit:
    """Audit a motion on the ground: ``traj`` (``t``, ``x``) of ``model``; ``ends`` how it
    ends: ``"liftoff"`` (a jump: the last sample is the lift-off state, F_v = 0, so the
    ground checks stop before it and ``fore_aft_at_liftoff`` is checked) or ``"stance"``
    (the feet stay on the ground to the last sample, e.g. rising from a chair: every sample
    is checked and the lift-off check is skipped); ``radau`` the dict of
    :func:`musclesim.tasks.cmj.verify_with_radau` (its ``difference_at_tf_m``), if run;
    ``intervals`` the dict of :func:`musclesim.integrate.reference.interval_defects`, the
    verification of an unstable motion, used in place of ``radau`` when given.

    With a seat (``model.seat``) the seat's checks are added (:func:`_seat_checks`).
    Returns an :class:`Audit`; see the module doc for the checks.
    """
    if ends not in ENDS:
        raise ValueError(f"audit: ends='{ends}' is not valid; valid: {', '.join(ENDS)}")
    t = np.asarray(traj.t, float)
    X = np.asarray(traj.x, float)
    if t.ndim != 1 or X.ndim != 2 or X.shape[0] != t.size or t.size < 2:
        raise ValueError(f"audit: traj must hold >= 2 samples of t (N,) and x (N, {model.nx}); "
                         f"got t {t.shape}, x {X.shape}")
    if X.shape[1] != model.nx:
        raise ValueError(f"audit: x has {X.shape[1]} columns, the model has {model.nx} states")
    dt = sample_durations(t)
    Q = X[:, :model.nq]
    lim = model.limits
    checks = [range_check(f"joint_range/{j}", t, dt, Q[:, i], lim.lower[i], lim.upper[i], "rad",
                          ANGLE_TOL) for i, j in enumerate(model.joint_names)]
    S = model.symbolic  # the exact model's twin (Model's Pinocchio evaluation to ~1e-13)
    G = _at_rows(S.grf, X) / model.body_weight  # F_h, F_v in BW (Model.ground_reaction)
    H = _at_rows(S.heel_force, X)[:, 0] / model.body_weight  # heel's share, BW
    contact = slice(0, t.size - 1) if ends == "liftoff" else slice(0, t.size)
    checks += _ground_checks(model, t, dt, G, contact)
    checks += [_toe_check(t, dt, G[:, 1] - H, contact)]
    heel = np.array([model.skeleton.point_positions(q, [model.heel_point])[0] for q in Q])
    checks += _heel_check(model, t, dt, heel[:, 2])
    checks += _heel_landing_check(t, heel[:, 2], G)
    checks += _muscle_checks(model, t, dt, X, Q)
    checks += [_radau_check(radau)] if intervals is None else _interval_checks(intervals)
    if model.seat is not None:
        checks += _seat_checks(model, t, dt, X)
    L = _at_rows(S.fibre_lengths, X)  # Model.fibre_lengths
    return Audit(checks, _constraint_rows(model, t, dt, Q, G, L, H, contact))


def _at_rows(fn, X: np.ndarray) -> np.ndarray:
    """A casadi Function of one column (the state, or q) evaluated at every row of X in one
    mapped call: (N, n_out). The audit's forces and fibre lengths at 4000 samples took 2.5 s
    through Model's per-sample Pinocchio calls, 0.1 s this way (the same model: the twin
    equals Model to ~1e-13, tests/test_model.py)."""
    out = fn.map(X.shape[0])(np.ascontiguousarray(X.T))
    return np.asarray(out[0] if isinstance(out, (list, tuple)) else out).T


def _ground_checks(model, t: np.ndarray, dt: np.ndarray, G: np.ndarray,
                   contact: slice) -> list[Check]:
    """F_v >= 0 over the ``contact`` samples (before lift-off, or all in stance) and the
    friction checks (:func:`friction_checks`)."""
    fh, fv = G[:, 0], G[:, 1]
    liftoff = contact.stop < t.size  # the last sample is the lift-off state (F_v = 0)
    k = int(np.argmin(fv[contact]))
    out = [Check("vertical_force_nonnegative", float(fv[contact].min()), 0.0, "BW",
                 "fail" if fv[contact].min() < -FORCE_TOL_BW else "pass",
                 where_s=float(t[k]), duration_s=float(dt[contact][fv[contact] < 0].sum()),
                 note="min F_v " + ("before lift-off" if liftoff else "in stance"))]
    mu = model.limits.friction
    if mu is None:
        return out + [Check("friction", None, None, "", "skip",
                            note="the model file gives no [ground] friction_coefficient")]
    if liftoff:
        out.append(Check("fore_aft_at_liftoff", float(abs(fh[-1])), LIFTOFF_FH_BW, "BW",
                         "fail" if abs(fh[-1]) > LIFTOFF_FH_BW + FORCE_TOL_BW else "pass",
                         where_s=float(t[-1]),
                         note="|F_h| at lift-off, where F_v = 0 and friction allows none"))
    else:
        out.append(Check("fore_aft_at_liftoff", None, LIFTOFF_FH_BW, "BW", "skip",
                         note="the motion ends in stance: no lift-off"))
    return out + friction_checks(t, fh, fv, mu, model.description.gravity)


def _toe_check(t: np.ndarray, dt: np.ndarray, toe: np.ndarray, contact: slice) -> Check:
    """The toe hinge's vertical force (F_v less the heel's, BW) >= 0 over the ``contact``
    samples: the foot pushes the floor, it cannot pull it (the centre of pressure between heel
    and toe)."""
    k = int(np.argmin(toe[contact]))
    low = float(toe[contact].min())
    return Check("toe_force_nonnegative", low, 0.0, "BW",
                 "fail" if low < -TOE_TOL_BW else "pass", where_s=float(t[k]),
                 duration_s=float(dt[contact][toe[contact] < -TOE_TOL_BW].sum()),
                 note="min of F_v less the heel spring's force in contact")


def _heel_check(model, t: np.ndarray, dt: np.ndarray, h: np.ndarray) -> list[Check]:
    """How deep the heel (height ``h`` per sample) goes below the floor, against the contact
    hinge's range."""
    c = model.contact_index
    lo_c = model.limits.lower[c]
    if not np.isfinite(lo_c):
        return []
    depth = -h
    heel_r = float(np.hypot(*np.asarray(model.description.heel.point)[[0, 2]]))
    allowed = heel_r * math.sin(-lo_c) if lo_c < 0 else 0.0
    k = int(np.argmax(depth))
    return [Check("heel_penetration", float(depth.max()), allowed, "m",
                  "fail" if depth.max() > allowed + 1e-9 else "pass",
                  where_s=float(t[k]), duration_s=float(dt[depth > allowed].sum()),
                  note=f"depth at the {model.joint_names[c]} range's lower end")]


def _heel_landing_check(t: np.ndarray, h: np.ndarray, G: np.ndarray) -> list[Check]:
    """``heel_landing`` (status ``info``): the fastest landing of the heel after it has left
    the floor — its downward speed where the heel point's height crosses zero (finite
    difference over the crossing samples) — and the peak vertical and fore-aft ground forces in
    the :data:`HEEL_LANDING_WINDOW_S` after it. A countermovement jump keeps the heel down or
    puts it down softly; an optimum that taps it down for an impulse shows here (the stiff
    heel spring of Eq. 29 turns a landing into a spike of a few milliseconds)."""
    up = h > HEEL_UP_M
    landings = [k for k in range(1, t.size) if up[k - 1] and not up[k]]
    if not landings:
        return [Check("heel_landing", 0.0, None, "m/s", "info",
                      note="the heel does not land again before lift-off")]
    speeds = [(h[k - 1] - h[k]) / max(t[k] - t[k - 1], 1e-12) for k in landings]
    i = int(np.argmax(speeds))
    k = landings[i]
    window = (t >= t[k - 1]) & (t <= t[k] + HEEL_LANDING_WINDOW_S)
    fv, fh = float(G[window, 1].max()), float(np.abs(G[window, 0]).max())
    return [Check("heel_landing", float(speeds[i]), None, "m/s", "info", where_s=float(t[k]),
                  note=f"{len(landings)} landing(s) of the heel; the fastest then peaks at "
                       f"F_v {fv:.2f} BW, |F_h| {fh:.2f} BW within "
                       f"{1e3 * HEEL_LANDING_WINDOW_S:.0f} ms")]


def _muscle_checks(model, t: np.ndarray, dt: np.ndarray, X: np.ndarray,
                   Q: np.ndarray) -> list[Check]:
    """Fibre lengths and velocities against their curves, and the guards of Eq. 30."""
    s = model.slices
    A, F = X[:, s["activation"]], X[:, s["tendon_force"]]
    L = _at_rows(model.symbolic.path, Q)  # Model.musculotendon_lengths
    diag = fibre_diagnostics(F, L, A, model.muscles)
    lo, hi = FIBRE_LENGTH_RANGE
    names = model.muscle_names
    out = [range_check(f"fibre_length/{m}", t, dt, diag["l_norm"][:, i], lo, hi, "lM0", 0.0)
           for i, m in enumerate(names)]
    for i, m in enumerate(names):
        v = np.abs(diag["v_norm"][:, i])
        kk = int(np.argmax(v))
        out.append(Check(f"fibre_velocity/{m}", float(v.max()), 1.0, "vmax",
                         "fail" if v.max() > 1.0 else "pass", where_s=float(t[kk]),
                         duration_s=float(dt[v > 1.0].sum()), note="max |vM| / vmax"))
    return out + [
        _guard("guard/fibre_velocity_clip", t, dt, diag["velocity_clipped"], names,
               note="required f_V clipped to [f_V(-50), f_V(50)] in Eq. 30"),
        _guard("guard/fibre_projection", t, dt, diag["projection_guard"], names,
               note="fibre projection held at 0.1 lM0"),
        _guard("guard/slack_tendon", t, dt, diag["slack_tendon"], names, info=True,
               note="F_T <= 0: no force, the rate clipped at 0 (physical; reported)")]


def _seat_checks(model, t: np.ndarray, dt: np.ndarray, X: np.ndarray) -> list[Check]:
    """``seat_penetration``: the deepest sinking of a seat contact point below the seat
    surface (behind its front edge) against :data:`SEAT_BAND_M`; ``seat_friction``: the
    largest |F_x| / F_z of a loaded point against the seat's μ (the regularised law keeps it
    below μ; checked on the recorded states); ``seat_off`` (info): the time after which the
    seat's force stays below :data:`SEAT_OFF_BW`, or none."""
    seat, bw, nq = model.seat, model.body_weight, model.nq
    pts = np.array([model.skeleton.point_positions(x[:nq], model.seat_points) for x in X])
    behind = pts[:, :, 0] < seat.front_edge
    depth = np.where(behind, seat.height - pts[:, :, 2], 0.0).max(axis=1)
    k = int(np.argmax(depth))
    out = [Check("seat_penetration", float(depth.max()), SEAT_BAND_M, "m",
                 "fail" if depth.max() > SEAT_BAND_M else "pass", where_s=float(t[k]),
                 duration_s=float(dt[depth > SEAT_BAND_M].sum()),
                 note="deepest seat point below the seat surface")]
    forces = [model.seat_forces(x[:nq], x[nq:2 * nq])[0] for x in X]  # (points, 2) each
    fx = np.array([f[:, 0] for f in forces])
    fz = np.array([f[:, 1] for f in forces])
    loaded = fz > 1e-3 * bw
    ratio = np.where(loaded, np.abs(fx) / np.maximum(fz, 1e-12), 0.0).max(axis=1)
    k = int(np.argmax(ratio))
    out.append(Check("seat_friction", float(ratio.max()), float(seat.friction), "",
                     "fail" if ratio.max() > seat.friction * (1 + 1e-9) else "pass",
                     where_s=float(t[k]), note="max |F_x|/F_z of a loaded seat point"))
    on = fz.sum(axis=1) / bw >= SEAT_OFF_BW
    if not on.any():
        return out + [Check("seat_off", None, None, "s", "info", note="never on the seat")]
    last = int(np.flatnonzero(on)[-1])
    if last == t.size - 1:
        return out + [Check("seat_off", None, None, "s", "info",
                            note="still on the seat at the end")]
    return out + [Check("seat_off", float(t[last + 1]), None, "s", "info",
                        where_s=float(t[last + 1]),
                        note=f"the seat's force stays below {SEAT_OFF_BW} BW from here")]


def _radau_check(radau: dict | None) -> Check:
    """The Radau re-simulation's jump height against the optimiser's (within RADAU_TOL_M)."""
    if radau is None or "difference_at_tf_m" not in radau:
        why = "not run" if radau is None else f"failed: {radau.get('error', '?')}"
        return Check("radau", None, RADAU_TOL_M, "m", "skip" if radau is None else "fail",
                     note=f"Radau re-simulation {why}")
    d = float(radau["difference_at_tf_m"])
    return Check("radau", abs(d), RADAU_TOL_M, "m", "fail" if not abs(d) <= RADAU_TOL_M else "pass",
                 note=f"|jump height (Radau, rtol {radau.get('rtol', 0):g}) - jump height "
                      f"(optimiser)|")


def _interval_checks(iv: dict) -> list[Check]:
    """The interval-wise verification (exact model, node to node) against its limits."""
    if "max_com_height_m" not in iv:
        return [Check("interval_defects", None, INTERVAL_COM_TOL_M, "m", "fail",
                      note=f"interval-wise verification failed: {iv.get('error', '?')}")]
    com, q = float(iv["max_com_height_m"]), float(iv["max_q"])
    used = (f"in place of the whole-motion Radau check (unstable open-loop): exact model, "
            f"Radau rtol {iv['rtol']:g}, from each of {iv['intervals']} mesh nodes to the next")
    return [Check("interval_defects/com_height", com, INTERVAL_COM_TOL_M, "m",
                  "pass" if com <= INTERVAL_COM_TOL_M else "fail",
                  where_s=float(iv["worst_com_height"]["t"]), note=used),
            Check("interval_defects/joint_angle", q, INTERVAL_ANGLE_TOL, "rad",
                  "pass" if q <= INTERVAL_ANGLE_TOL else "fail",
                  where_s=float(iv["worst_q"]["t"]),
                  note=f"largest in {iv['worst_q']['state']} ({used})")]


def _constraint_rows(model, t: np.ndarray, dt: np.ndarray, Q: np.ndarray, G: np.ndarray,
                     L: np.ndarray, H: np.ndarray, contact: slice
                     ) -> dict[str, dict[str, float]]:
    """Each validity row's integral (the path constraint's, left rectangle rule over the
    contact phase) and maximum over the ``contact`` samples."""
    lim, bw = model.limits, model.body_weight
    G_rows = np.array([lim.rows(q, g * bw, bw, l_norm=ln, heel=h * bw)
                       for q, g, ln, h in zip(Q, G, L, H, strict=True)])
    w = np.where(np.arange(t.size) < t.size - 1, dt, 0.0)  # the contact phase, as integrated
    return {n: {"integral": float(900.0 * np.sum(np.maximum(G_rows[:, i], 0.0) ** 2 * w)),
                "max_g": float(G_rows[contact, i].max())}
            for i, n in enumerate(lim.row_names(model.muscle_names, toe=True))}
