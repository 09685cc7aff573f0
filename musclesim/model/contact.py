"""Heel contact: one-sided torsional spring-damper at the MTP hinge (assets/README.md §6).

The paper keeps the foot flat before heel-off with a "highly-stiff, damped, torsional spring"
at the toes, T(theta, theta-dot) in Eq. 29 (Pandy, Anderson & Hull 1992). Its form and values
are not published; the law below and its constants are the model file's (*our choice* there):

    tau = max(0, -k q_mtp - c qd_mtp)  if q_mtp < 0, else 0,

with k = 20000 N m/rad and c = 260 N m s/rad (assets/README.md §6, ``[heel_spring]``). It acts on
q_mtp only and pushes the heel up; max(0, .) keeps the damper from pulling the heel down as it
leaves the ground. The constants are required arguments, read from the model file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from musclesim.model.backend import NP

#: Smoothing widths of the heel law's kinks (the smoothed twin only, *our choice*): the
#: contact switch at q_mtp = 0 in rad (0.1 mrad, against a static deflection of ~5 mrad), the
#: one-sided damper in N m.
HEEL_ANGLE_WIDTH = 1e-4
HEEL_TORQUE_WIDTH = 1.0


@dataclass(frozen=True)
class HeelSpring:
    """One-sided torsional spring-damper on q_mtp.

    Attributes
    ----------
    stiffness : k [N m/rad], > 0
    damping : c [N m s/rad], >= 0
    """

    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.stiffness) and self.stiffness > 0.0):
            raise ValueError(f"HeelSpring: stiffness = {self.stiffness} must be positive")
        if not (np.isfinite(self.damping) and self.damping >= 0.0):
            raise ValueError(f"HeelSpring: damping = {self.damping} must be non-negative")

    def torque(self, q_mtp: Any, qd_mtp: Any, xp: Any = NP) -> Any:
        """Generalised force on q_mtp [N m]: max(0, -k q - c qd) if q < 0, else 0 (§6),
        written max(0, k max(-q, 0) - c qd [q < 0]) so that its kinks smooth
        (:mod:`musclesim.model.backend`)."""
        w = HEEL_ANGLE_WIDTH
        spring = self.stiffness * xp.relu(-q_mtp, w)
        damper = self.damping * qd_mtp * xp.step(-q_mtp, w)
        return xp.relu(spring - damper, HEEL_TORQUE_WIDTH)

    def static_deflection(self, torque: Any) -> Any:
        """q_mtp [rad] at which the spring alone carries ``torque`` >= 0 at rest: -torque/k."""
        return -np.asarray(torque, dtype=float) / self.stiffness

    def damping_ratio(self, I_eff: float) -> float:
        """zeta = c / (2 sqrt(k I_eff)) of the heel mode with inertia I_eff [kg m^2]."""
        return float(self.damping / (2.0 * np.sqrt(self.stiffness * I_eff)))

    def eigenvalues(self, I_eff: float) -> np.ndarray:
        """Roots [1/s] of I_eff s^2 + c s + k = 0 (the heel mode while the heel is down).

        I_eff is the inertia seen by q_mtp with the other joints free, 1/(M^-1)_00. Returns a
        complex array of two roots, the one with the larger imaginary part (or the faster
        real root) first.
        """
        if not (np.isfinite(I_eff) and I_eff > 0.0):
            raise ValueError(f"HeelSpring.eigenvalues: I_eff = {I_eff} must be positive")
        disc = complex(self.damping**2 - 4.0 * I_eff * self.stiffness)
        root = np.sqrt(disc)
        s1 = (-self.damping + root) / (2.0 * I_eff)
        s2 = (-self.damping - root) / (2.0 * I_eff)
        return np.array(sorted([s1, s2], key=lambda s: (-s.imag, s.real)), dtype=complex)
