"""The result of :func:`musclesim.ocp.solve`: success, message, z, J, constraints, trajectory."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.trajectory import Trajectory


@dataclass(frozen=True)
class Solution:
    """Outcome of a parameter optimisation.

    Attributes: ``success``, ``message`` (actionable when unsuccessful), ``z`` (Eq. 24, physical
    units), ``J`` (Eq. 26), ``constraints`` (physical values by group: "terminal_equality" = 0,
    "terminal_inequality" <= 0, "path" <= 0, "ordering" <= 0), ``max_violation``, ``nit``,
    ``nfev`` (distinct points integrated for the NLP), ``ngev`` (gradients), ``integrations``
    (all forward integrations including finite-difference perturbations), ``wall_time`` (s),
    ``tf`` (the final time: with an EventTime the event time, the horizon being
    ``info["horizon"]``), ``trajectory`` (up to t_f) and ``history`` (one dict per iteration).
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
        out = self._control_fn(np.atleast_1d(arr))
        return out[0] if arr.ndim == 0 else out
