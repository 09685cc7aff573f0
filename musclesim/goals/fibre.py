"""Fibre (contractile element) length, velocity and force from the tendon-force state.

The metabolic models need the fibre's length l_M, its velocity v_M (the contractile-element
velocity v_CE) and the contractile-element force F_CE. The model's state holds the tendon force
F_T, not the fibre length, and no function of :mod:`musclesim.model.musculotendon` returns v_M;
:func:`fibre_kinematics` obtains them from the model's own functions, without repeating their
formulas:

* l_M, cos(alpha), l_M/lM0 from :func:`~musclesim.model.musculotendon.fibre_state` at the
  transmitted force max(F_T, 0), as :func:`~musclesim.model.musculotendon.tendon_force_rate`
  evaluates them;
* dF_T/dt from :func:`~musclesim.model.musculotendon.tendon_force_rate` (Eq. 30, the model's
  state derivative);
* v_M by inverting Eq. 30's last line, dF_T/dt = kT (v_MT - v_M / cos(alpha))
  (assets/README.md §4):

      v_M = cos(alpha) (v_MT - (dF_T/dt) / kT).

  Wherever the slack-tendon hold of Eq. 30 is inactive this is exactly the chain's
  v_M = f_V^-1(f_V) vmax lM0 (the f_V the fibre needs), and wherever neither numerical guard
  is active (F_T > 0, fibre projection above its floor) it is the time derivative of the fibre
  length along the motion, d l_M/dt. With a slack tendon whose force the model holds at zero
  the tendon length stays at lTs and the formula gives v_M = cos(alpha) v_MT: the fibre follows
  the musculotendon unit.
* F_CE = F_T / cos(alpha) - F0 f_PE(l_M/lM0): the fibre force F_M = F_T / cos(alpha) less the
  passive element's (assets/README.md §4: F_M / F0 = a f_L f_V + f_PE, so F_CE = a f_L f_V F0
  with the f_V of the chain).

Everything takes ``xp`` (numpy or casadi, exact or smoothed): the smoothed namespace smooths the
model's own kinks exactly as the smoothed twin (``model.smoothed``) does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..model import curves
from ..model.backend import NP
from ..model.musculotendon import (
    TENDON_FORCE_WIDTH,
    MuscleParameters,
    fibre_state,
    tendon_force_rate,
)


@dataclass(frozen=True)
class FibreKinematics:
    """Per-muscle fibre quantities (arrays of the inputs' shape), SI units.

    Attributes: ``l_M`` fibre length [m]; ``l_norm`` = l_M / lM0 [-]; ``cos_alpha`` [-];
    ``v_M`` fibre (contractile element) velocity [m/s], lengthening positive; ``F_M`` fibre
    force [N]; ``F_CE`` contractile-element force [N]; ``tendon_force_rate`` dF_T/dt [N/s]
    (Eq. 30).
    """

    l_M: Any
    l_norm: Any
    cos_alpha: Any
    v_M: Any
    F_M: Any
    F_CE: Any
    tendon_force_rate: Any


def fibre_kinematics(F_T: Any, l_MT: Any, v_MT: Any, a: Any, p: MuscleParameters,
                     xp: Any = NP) -> FibreKinematics:
    """Fibre length, velocity and forces of every muscle (module docstring).

    Parameters
    ----------
    F_T : tendon force [N]; l_MT : musculotendon length [m]; v_MT : its lengthening velocity
        [m/s]; a : activation [-] (shape (n,) or (B, n) numpy, (n, 1) casadi)
    p : MuscleParameters
    xp : ``NP``, ``CA`` or ``smooth_casadi(factor)``
    """
    dF = tendon_force_rate(F_T, l_MT, v_MT, a, p, xp)
    F_pos = xp.relu(F_T, TENDON_FORCE_WIDTH * p.F0)  # the force the tendon transmits
    _, l_M, cos_alpha, l_norm = fibre_state(F_pos, l_MT, p, xp)
    v_M = cos_alpha * (v_MT - dF / p.kT)
    F_M = F_pos / cos_alpha
    F_CE = F_M - p.F0 * curves.passive_force_length(l_norm, xp)
    return FibreKinematics(l_M=l_M, l_norm=l_norm, cos_alpha=cos_alpha, v_M=v_M, F_M=F_M,
                           F_CE=F_CE, tendon_force_rate=dF)
