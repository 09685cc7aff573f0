"""A trajectory: time, states and controls addressed by name."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """States (N, nx) and controls (N, nu) on the time grid t (N,), with their names.

    ``traj["q/knee"]`` gives one column; ``extra`` holds derived signals (GRF, COM, ...) by name
    (for an optimiser's trajectory also the augmented states: ``"running_cost"``, the integral of
    L (Eq. 10), and ``"path_integral_i"`` (Eq. 13)). The simulators, the optimiser and the file
    readers all return this one class.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    events: dict[str, float] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.state_names:
            return self.x[:, self.state_names.index(name)]
        if name in self.control_names:
            return self.u[:, self.control_names.index(name)]
        if name in self.extra:
            return self.extra[name]
        if name in ("time", "t"):
            return self.t
        from .errors import closest

        raise KeyError(f"no signal '{name}' {closest(name, self.names)}".strip())

    @property
    def names(self) -> tuple[str, ...]:
        return ("time", *self.state_names, *self.control_names, *self.extra)

    @property
    def states(self) -> np.ndarray:
        """States (N, nx) (alias of ``x``)."""
        return self.x

    @property
    def controls(self) -> np.ndarray:
        """Controls (N, nu) (alias of ``u``)."""
        return self.u

    @property
    def tf(self) -> float:
        """The final time, t[-1]."""
        return float(self.t[-1])

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as a column, in a stable order (time first)."""
        return {n: self[n] for n in self.names}

    def with_extra(self, **signals: np.ndarray) -> Trajectory:
        extra = dict(self.extra)
        extra.update(signals)
        return Trajectory(self.t, self.x, self.u, self.state_names, self.control_names, extra,
                          dict(self.events))
