"""Closed-form optimal control problems shared by the transcription tests."""

from __future__ import annotations

import casadi as ca

from musclesim.ocp import FreeFinalTime, Problem


def minimum_time(*, speed_limit: float | None = None, guess: float = 1.5) -> Problem:
    """s'' = u, |u| <= 1, rest to rest over 1 m in minimum time: bang-bang, T* = 2 s with the
    switch at 1 s. ``speed_limit``: v <= limit as a state path constraint (at 0.9 m/s it is
    active: the optimum then coasts; without it T* = 2 s)."""
    path = None if speed_limit is None else (lambda t, x: ca.vertcat(x[1] - speed_limit))
    return Problem(
        dynamics=lambda t, x, u: ca.vertcat(x[1], u[0]), x0=[0.0, 0.0],
        state_names=["s", "v"], control_names=["u"],
        final_time=FreeFinalTime(lower=0.5, upper=5.0, guess=guess),
        terminal_cost=lambda tf, xf: tf,
        terminal_equality=lambda tf, xf: ca.vertcat(xf[0] - 1.0, xf[1]),
        path_state_inequality=path,
        control_bounds={"u": (-1.0, 1.0)}, backend="casadi", name="min_time")
