"""The layout of the parameter optimisation problem (Eqs. 16-28) shared by both backends.

It fixes the parameter vector z (Eq. 24), its bounds and default guess, the integration grid, the
augmented state y (Eqs. 7-15: x, then the running-cost state x_{n+1}, then one integral state per
path constraint in "integral" mode) and the constraint vector

    c(z) = [psi (p, = 0) | theta (k, <= 0) | path (<= 0) | switch ordering (<= 0)]

where "path" is ``x_{n+i}(t_f) - path_epsilon`` per path constraint (integral mode, Eq. 15) or
``S`` and ``C`` at the sampled grid points (nodes mode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.integrate.schemes import FixedStepScheme, get_scheme
from musclesim.ocp.controls import (
    NodalControls,
    Parameterization,
    PulseControls,
    SwitchingControls,
)
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import FreeFinalTime, Problem

DEFAULT_MIN_STEPS = 200
DEFAULT_MAX_PATH_POINTS = 200


@dataclass(frozen=True)
class Dims:
    """Sizes of the problem's functions: p (Eq. 3), k (Eq. 20), r (Eq. 5), q (Eq. 4)."""

    p: int
    k: int
    r: int
    q: int


@dataclass(frozen=True)
class ShootingLayout:
    """Everything about z, the grid and c(z) that does not depend on the backend."""

    problem: Problem
    method: ParameterOptimization
    dims: Dims
    params: Parameterization
    scheme: FixedStepScheme
    steps_per_arc: int
    arcs: int
    lb: np.ndarray
    ub: np.ndarray
    guess: np.ndarray
    samples: np.ndarray  # grid indices (1..N) at which path constraints are sampled

    @property
    def n_grid_steps(self) -> int:
        """Total number of integration steps N."""
        return self.steps_per_arc * self.arcs

    @property
    def nz(self) -> int:
        """Number of parameters, m*w (+1 when t_f, or an event horizon, is free)."""
        return self.params.n_params + (1 if self.time_parameter else 0)

    @property
    def time_parameter(self) -> bool:
        """Whether z ends with a time: a free t_f (Eq. 24) or a free event horizon T."""
        ev = self.problem.event
        return self.problem.free_final_time or (ev is not None and ev.free_horizon)

    @property
    def n_aug(self) -> int:
        """Size of the augmented state y (Eq. 17)."""
        return self.problem.n + (1 if self.problem.running_cost is not None else 0) + \
            (self.n_path if self.integral_mode else 0)

    @property
    def integral_mode(self) -> bool:
        """Path constraints as integrals (Eqs. 12-15): one per row, or one of their sum."""
        return self.method.path_constraints in ("integral", "summed")

    @property
    def n_path(self) -> int:
        d = self.dims
        rows = d.r + d.q
        if self.method.path_constraints == "summed":
            return 1 if rows else 0
        if self.integral_mode:
            return rows
        return rows * int(self.samples.size)

    @property
    def n_order(self) -> int:
        ordered = isinstance(self.params, (SwitchingControls, PulseControls))
        return self.params.ordering().shape[0] if ordered else 0

    @property
    def n_eq(self) -> int:
        return self.dims.p

    @property
    def nc(self) -> int:
        return self.dims.p + self.dims.k + self.n_path + self.n_order

    def constraint_groups(self) -> dict[str, slice]:
        """Slices of c(z) per group: terminal_equality, terminal_inequality, path, ordering."""
        d = self.dims
        edges = np.cumsum([0, d.p, d.k, self.n_path, self.n_order])
        names = ("terminal_equality", "terminal_inequality", "path", "ordering")
        return {n: slice(int(edges[i]), int(edges[i + 1])) for i, n in enumerate(names)}

    def tf(self, z: np.ndarray) -> np.ndarray:
        """Final time(s) of parameter vector(s) z (last axis); with an :class:`EventTime`, the
        integration horizon T (the span of the grid and of the normalised node times)."""
        z = np.asarray(z, float)
        if self.time_parameter:
            return z[..., -1]
        event = self.problem.event
        if event is not None:
            return np.full(z.shape[:-1], event.horizon)
        return np.full(z.shape[:-1], float(self.problem.final_time))

    def violation(self, c: np.ndarray) -> float:
        """Max constraint violation: |c_eq| and max(c_ineq, 0)."""
        c = np.asarray(c, float)
        if c.size == 0:
            return 0.0
        eq = np.abs(c[: self.n_eq])
        ineq = np.maximum(c[self.n_eq :], 0.0)
        return float(np.max(np.concatenate([eq, ineq]))) if c.size else 0.0

    def nodal_tau(self) -> np.ndarray:
        """Normalised times of the nodal points (nodal parameterisations)."""
        p = self.params
        if isinstance(p, NodalControls):
            if p.kind == "linear":
                return np.linspace(0.0, 1.0, p.nodes)
            return (np.arange(p.nodes) + 0.5) / p.nodes
        raise MusclesimError("nodal_tau: switching controls have no nodes")


def _first_upper(problem: Problem, method: ParameterOptimization) -> tuple[bool, ...]:
    """Whether each bang-bang control starts at its upper bound (``method.first_level``)."""
    fl = method.first_level
    if isinstance(fl, str):
        return tuple(fl == "upper" for _ in problem.control_names)
    for key in fl:
        problem.control_index(key)
    return tuple(fl.get(c, "upper") == "upper" for c in problem.control_names)


def build_layout(
    problem: Problem, method: ParameterOptimization, dims: Dims
) -> ShootingLayout:
    """Lay out z, the grid and c(z) for ``problem`` under ``method``."""
    lo, up = problem.control_lower, problem.control_upper
    if method.parameterization == "switching":
        params: Parameterization = SwitchingControls(method.switches, lo, up,
                                                     _first_upper(problem, method))
        arcs = params.arcs
        total = method.steps if method.steps is not None else DEFAULT_MIN_STEPS
        per_arc = max(1, math.ceil(total / arcs))
    elif method.parameterization == "pulse":
        params = PulseControls(lo, up, _first_upper(problem, method))
        arcs = 1
        per_arc = method.steps if method.steps is not None else DEFAULT_MIN_STEPS
    else:
        params = NodalControls(method.parameterization, method.nodes, lo, up)
        arcs = 1
        iv = params.intervals
        if method.steps is None:
            per_arc = iv * math.ceil(DEFAULT_MIN_STEPS / iv)
        else:
            per_arc = method.steps
    scheme = get_scheme(method.scheme)
    plb, pub = params.bounds()
    pg = params.guess()
    if problem.free_final_time:
        ft = problem.final_time
        assert isinstance(ft, FreeFinalTime)
        plb = np.append(plb, ft.lower)
        pub = np.append(pub, ft.upper)
        pg = np.append(pg, ft.guess)
    elif problem.event is not None and problem.event.free_horizon:
        ev = problem.event
        assert ev.horizon_bounds is not None
        plb = np.append(plb, ev.horizon_bounds[0])
        pub = np.append(pub, ev.horizon_bounds[1])
        pg = np.append(pg, ev.horizon)
    n_steps = per_arc * arcs
    n_samp = method.path_points or min(n_steps, DEFAULT_MAX_PATH_POINTS)
    n_samp = min(n_samp, n_steps)
    samples = np.unique(np.round(np.linspace(0, n_steps, n_samp + 1)[1:]).astype(int))
    return ShootingLayout(
        problem=problem,
        method=method,
        dims=dims,
        params=params,
        scheme=scheme,
        steps_per_arc=per_arc,
        arcs=arcs,
        lb=plb,
        ub=pub,
        guess=pg,
        samples=samples,
    )
