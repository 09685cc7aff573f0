"""The result of :func:`musclesim.ocp.solve`: success, message, z, J, constraints, trajectory."""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError, closest


@dataclass(frozen=True)
class Trajectory:
    """States and controls on the integration grid (t in s), addressed by name.

    ``traj["x1"]`` is one state or control history; ``traj.states`` is (len(t), n) and
    ``traj.controls`` (len(t), m); ``traj.tf`` the final time. Controls on the grid are
    right-continuous (at a switch the new value is shown). ``extra`` holds the augmented states:
    ``"running_cost"`` (the integral of L, Eq. 10) and ``"path_integral_i"`` (Eq. 13).
    """

    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    tf: float
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.state_names:
            return self.states[:, self.state_names.index(name)]
        if name in self.control_names:
            return self.controls[:, self.control_names.index(name)]
        if name == "t":
            return self.t
        if name in self.extra:
            return self.extra[name]
        names = [*self.state_names, *self.control_names, *self.extra]
        raise MusclesimError(f"trajectory has no '{name}'; {closest(name, names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return ("t", *self.state_names, *self.control_names)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write t, states and controls with a header of their names."""
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(self.names)
            for row in np.column_stack([self.t, self.states, self.controls]):
                w.writerow([repr(float(v)) for v in row])


@dataclass(frozen=True)
class Solution:
    """Outcome of a parameter optimisation.

    Attributes: ``success``, ``message`` (actionable when unsuccessful), ``z`` (Eq. 24, physical
    units), ``J`` (Eq. 26), ``constraints`` (physical values by group: "terminal_equality" = 0,
    "terminal_inequality" <= 0, "path" <= 0, "ordering" <= 0), ``max_violation``, ``nit``,
    ``nfev`` (distinct points integrated for the NLP), ``ngev`` (gradients), ``integrations``
    (all forward integrations including finite-difference perturbations), ``wall_time`` (s),
    ``tf``, ``trajectory`` and ``history`` (one dict per iteration).
    """

    success: bool
    message: str
    z: np.ndarray
    J: float
    constraints: Mapping[str, np.ndarray]
    max_violation: float
    nit: int
    nfev: int
    ngev: int
    integrations: int
    wall_time: float
    tf: float
    trajectory: Trajectory | None
    history: tuple[dict[str, Any], ...]
    _control_fn: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    info: Mapping[str, Any] = field(default_factory=dict)

    def controls(self, t: float | np.ndarray) -> np.ndarray:
        """The optimal control history u(t): shape (m,) for scalar t, else (len(t), m)."""
        arr = np.asarray(t, float)
        out = self._control_fn(np.atleast_1d(arr) / self.tf)
        return out[0] if arr.ndim == 0 else out
