"""Event-terminated final time (:class:`~musclesim.ocp.problem.EventTime`): the rule, and the
method settings it supports. Both backends read it off their step map's outputs with one reader
(:class:`musclesim.ocp.shooting.ShootingReader`).

The grid of Eq. 22 spans the fixed horizon [0, T]. The step map evaluates the event signal
``g(t, x, u, f(t, x, u))`` at every grid point (an output row); the event step k is the first
one in which g changes sign ("falling": g_{k-1} > 0 >= g_k; "rising": g_{k-1} < 0 <= g_k), and the
crossing is interpolated linearly inside it, s = g_{k-1} / (g_{k-1} - g_k),
t_e = t_{k-1} + s (t_k - t_{k-1}). Every quantity read at the event is the same interpolation of
its values at the two grid points: the augmented state y (Eqs. 7-15: the running-cost state
x_{n+1} of Eq. 9 and the path-constraint integrals of Eq. 13, which so stop at the event), and
the terminal cost phi (Eq. 6) and terminal constraints (Eqs. 19, 20),
phi_e = phi(t_{k-1}, x_{k-1}) + s (phi(t_k, x_k) - phi(t_{k-1}, x_{k-1})). No step-size-dependent
event logic is used: for a fixed k these are smooth functions of z, and they are continuous when
the crossing moves into the neighbouring step.

A parameter vector whose trajectory does not cross on the grid is a failed evaluation
(``ok = False``): the step-size safeguard (:mod:`musclesim.ocp.nlp`) reports it to the optimiser
as far worse than the current iterate, so the line search shortens the step, and finite
differences reverse (or zero) such a perturbation.
"""

from __future__ import annotations

from musclesim.errors import MusclesimError
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import Problem


def check_event_method(problem: Problem, method: ParameterOptimization) -> None:
    """Reject the method settings that the event shooting does not support (yet)."""
    if problem.event is None:
        return
    if method.path_constraints == "nodes":
        raise MusclesimError(
            f"Problem '{problem.name}': an EventTime final time needs "
            f"integral path constraints (Eqs. 12-15, stopped at the event); 'nodes' would "
            f"need a varying number of sampled rows"
        )
    if method.nlp == "ipopt":
        raise MusclesimError(
            f"Problem '{problem.name}': nlp='ipopt' is not available with an EventTime final "
            f"time (the event step is chosen numerically); use 'slsqp' or 'trust-constr'"
        )
