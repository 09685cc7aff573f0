"""Goals: the running-cost integrands L of Eq. 6 (J = phi + int L dt) an optimal-control task
chooses, each with its published source, on the numpy and the casadi backends.

::

    from musclesim import goals
    L = 0.5 * goals.MetabolicEnergy(model) + goals.ForceRate(model)
    problem = Problem(..., **goals.cost_terms(L))          # running_cost + batched twin

=======================  ============================================  ============
goal                     integrand                                     unit
=======================  ============================================  ============
:class:`MetabolicEnergy` Umberger et al. 2003 (or Bhargava et al. 2004)  W
:class:`ForceRate`       sum (dF_T/dt / F0)^2 (Pandy et al. 1995)       1/s^2
:class:`ForceImpulse`    sum F_T, or F_T / F0 (Pandy et al. 1995)       N or -
:class:`Effort`          sum a^p or u^p, optionally volume-weighted     -
:class:`Tracking`        sum w (s - r(t))^2 of named signals            w x unit^2
=======================  ============================================  ============

Every muscle sum counts both legs (``model.legs``); see :mod:`musclesim.goals.base` for the
call conventions, the backend detection of :func:`running_cost` and smoothing.
"""

from .base import Goal, Sum, Weighted, batched_running_cost, cost_terms, running_cost
from .effort import Effort, fibre_volumes
from .fibre import FibreKinematics, fibre_kinematics
from .force_rate import ForceRate
from .impulse import ForceImpulse
from .metabolic import MetabolicEnergy, load_fibre_types, muscle_mass
from .tracking import Tracking

__all__ = [
    "Effort",
    "FibreKinematics",
    "ForceImpulse",
    "ForceRate",
    "Goal",
    "MetabolicEnergy",
    "Sum",
    "Tracking",
    "Weighted",
    "batched_running_cost",
    "cost_terms",
    "fibre_kinematics",
    "fibre_volumes",
    "load_fibre_types",
    "muscle_mass",
    "running_cost",
]
