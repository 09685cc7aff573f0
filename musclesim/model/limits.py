"""Joint ranges, foot-ground friction and passive limit moments: what keeps a motion possible.

The paper constrains only hyperextension of the knee and hip during ground contact (Pandy,
Anderson & Hull 1992, Fig. 1 step 6). An optimiser that searches hard finds every motion the
model leaves open, so the model files carry the whole admissible set and every optimal-control
problem built from a model enforces it:

* **joint ranges**: the URDF's ``<limit lower upper>`` of every joint (rad, q convention), read
  by :func:`musclesim.model.description.read_urdf`; the paper's hyperextension constraint is two
  of these range ends (knee upper 0, hip lower 0);
* **friction**: ``[ground] friction_coefficient`` μ of the model TOML, |F_h| ≤ μ F_v at the toe
  contact while the foot is on the ground;
* **the toe pushes**: the ground's vertical force less the heel spring's is what the toe hinge
  carries, and a foot cannot pull the floor: F_v − heel force ≥ 0 (the centre of pressure
  between heel and toe). The toe hinge itself is a pin that would hold any pull;
* optionally, **passive limit moments** (``[passive_joint_moments]``): the smooth
  double-exponential form of Anderson & Pandy (1999), added to the joint torques of Eq. 29.

:meth:`ValidityLimits.rows` gives the path-constraint rows g ≤ 0 of the first two, for the integral
form of Eqs. 12–15; the audit (:mod:`musclesim.audit`) checks the same quantities on a solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .backend import NP
from .description import JointRange, PassiveMomentSpec

#: Margin by which the optimal-control path constraints shrink each joint range (rad). The
#: integral form of Eqs. 12–15 admits a small violation (∫ max(g, 0)² dt ≤ ε); with the range
#: shrunk by this margin that slack stays inside the anatomical range the audit checks.
#: *Our choice*: 0.5°.
RANGE_MARGIN = math.radians(0.5)

#: The friction rows use (1 − FRICTION_MARGIN) μ for the same reason (*our choice*: 3 %; with
#: 2 % and the toe row the Eq. 31 comparator's optimum spent its integral budget on friction
#: and needed 0.82 > μ = 0.8 for 1.1 ms).
FRICTION_MARGIN = 0.03

#: Admissible normalised fibre lengths lM/lM0: where the active force–length curve (De Groote
#: et al. 2016) has fallen to about 2 % of its peak at the short end, and where the passive
#: curve (Thelen 2003, f_PE(1.6) = 1) reaches the muscle's isometric force at the long end.
#: *Our choice*: a fibre outside is either useless or stretched beyond what passive tissue
#: bears. The audit checks it; problems that pass fibre lengths to :meth:`ValidityLimits.rows`
#: constrain it (a slow, deep squat otherwise shortens the rectus femoris to 0.26 lM0).
FIBRE_LENGTH_RANGE = (0.4, 1.6)
#: The fibre rows shrink that range by this much (lM0), like the joint ranges' margin.
FIBRE_MARGIN = 0.01
#: The toe row (F_v − heel force ≥ 0) admits this pull (BW) in the optimiser's rows: at
#: lift-off F_v = 0 (the phase end) while the smoothed twin's heel law keeps a floor of half its
#: 1 N m width over the heel's lever, 2.8 N; without the slack the two cannot both hold and
#: collocation of the jump stalls. *Ours*: 0.005 BW (3.8 N), half the audit's tolerance
#: (``musclesim.audit.TOE_TOL_BW``).
TOE_SLACK_BW = 0.005


@dataclass(frozen=True)
class ValidityLimits:
    """The admissible set of a model, in the form the path constraints and the audit need.

    ``ranges`` in state order of the joints (rad, q convention), ``friction`` μ or None.
    """

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    friction: float | None

    @classmethod
    def of(cls, joint_names: tuple[str, ...], ranges: dict[str, JointRange],
           friction: float | None) -> ValidityLimits:
        lo = np.array([ranges[j].lower if j in ranges else -np.inf for j in joint_names])
        up = np.array([ranges[j].upper if j in ranges else np.inf for j in joint_names])
        return cls(tuple(joint_names), lo, up, friction)

    def row_names(self, muscles: tuple[str, ...] = (), toe: bool = False) -> tuple[str, ...]:
        """Names of the rows :meth:`rows` returns, in order (``muscles``: the names of the
        fibre lengths given to it, if any; ``toe``: whether the heel force was given)."""
        names = [f"{j}: q <= upper" for j, u in zip(self.joint_names, self.upper, strict=True)
                 if np.isfinite(u)]
        names += [f"{j}: q >= lower" for j, lo in zip(self.joint_names, self.lower, strict=True)
                  if np.isfinite(lo)]
        if self.friction is not None:
            names += ["friction: F_h <= mu F_v", "friction: -F_h <= mu F_v"]
        lo, up = FIBRE_LENGTH_RANGE
        names += [f"{m}: lM/lM0 <= {up:g}" for m in muscles]
        names += [f"{m}: lM/lM0 >= {lo:g}" for m in muscles]
        names += ["toe: F_v - heel force >= 0"] if toe else []
        return tuple(names)

    def rows(self, q: Any, grf: Any, body_weight: float, *, margin: bool = True,
             l_norm: Any = None, heel: Any = None) -> list:
        """Path-constraint rows g ≤ 0 (rad, body weights for friction, lM0 for fibres) at one
        state.

        ``q`` the joint angles, ``grf`` = (F_h, F_v) in N (numbers or casadi expressions),
        ``l_norm`` the normalised fibre lengths (or None: no fibre rows), ``heel`` the heel
        spring's vertical force in N (:meth:`musclesim.model.model.Model.heel_force`; or None:
        no toe row): the toe hinge carries F_v less the heel's force, and it can push the foot
        but not pull it (the centre of pressure between heel and toe). With ``margin`` the
        ranges are shrunk by :data:`RANGE_MARGIN`, μ by :data:`FRICTION_MARGIN` and the fibre
        range by :data:`FIBRE_MARGIN` and the toe row admits :data:`TOE_SLACK_BW` (the
        optimiser's rows); without, the plain limits.
        """
        d = RANGE_MARGIN if margin else 0.0
        out = [q[i] - (u - d) for i, u in enumerate(self.upper) if np.isfinite(u)]
        out += [(lo + d) - q[i] for i, lo in enumerate(self.lower) if np.isfinite(lo)]
        if self.friction is not None:
            mu = self.friction * ((1.0 - FRICTION_MARGIN) if margin else 1.0)
            fh, fv = grf[0] / body_weight, grf[1] / body_weight
            out += [fh - mu * fv, -fh - mu * fv]
        if l_norm is not None:
            lo, up = FIBRE_LENGTH_RANGE
            dm = FIBRE_MARGIN if margin else 0.0
            n = l_norm.shape[0] if hasattr(l_norm, "shape") else len(l_norm)
            out += [l_norm[i] - (up - dm) for i in range(n)]
            out += [(lo + dm) - l_norm[i] for i in range(n)]
        if heel is not None:
            out.append((heel - grf[1]) / body_weight - (TOE_SLACK_BW if margin else 0.0))
        return out


class PassiveLimitMoments:
    """Coordinate limit moments τ = k1 e^{k2 (q − θ2)} + k3 e^{k4 (q − θ1)} per joint
    (Anderson & Pandy 1999), times the bilateral factor ``legs``; zero on joints without
    constants. Evaluates on numbers (``xp=NP``) or casadi expressions (``xp=CA``)."""

    def __init__(self, spec: PassiveMomentSpec, joint_names: tuple[str, ...], legs: int) -> None:
        self.joint_names = tuple(joint_names)
        self.legs = legs
        self.terms = [(i, spec.constants[j]) for i, j in enumerate(joint_names)
                      if j in spec.constants]

    def torque(self, q: Any, xp: Any = NP) -> list:
        """Generalised forces (one entry per joint, N m)."""
        out: list = [0.0] * len(self.joint_names)
        for i, ((k1, k2, k3, k4), (th1, th2)) in self.terms:
            out[i] = self.legs * (k1 * xp.exp(k2 * (q[i] - th2)) + k3 * xp.exp(k4 * (q[i] - th1)))
        return out
