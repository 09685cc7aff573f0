"""The optimal control problem, Eqs. 1-6, independent of any particular model.

A :class:`Problem` holds the system ``xdot = f(t, x, u)`` (Eq. 1), the initial state (Eq. 2), the
performance index ``J = phi(t_f, x_f) + int_0^{t_f} L dt`` (Eq. 6), the terminal equality
constraints ``psi = 0`` (Eq. 3), terminal inequality constraints ``theta <= 0`` (Eq. 20), the
control and state path inequality constraints ``C(t, x, u) <= 0`` (Eq. 4) and ``S(t, x) <= 0``
(Eq. 5), the control bounds and a fixed, free or event-defined (:class:`EventTime`) final time.
States and controls are named, so that bounds and results are addressed by name.

Call signatures (time first, SI units throughout):

* ``dynamics(t, x, u) -> xdot``; ``x`` has shape ``(n,)`` and ``u`` shape ``(m,)`` on the numpy
  backend; on the casadi backend they are casadi column symbols and the function must return a
  casadi expression (or a list of them).
* ``terminal_cost(tf, xf) -> float``; ``running_cost(t, x, u) -> float``;
  ``terminal_equality(tf, xf) -> (p,)``; ``terminal_inequality(tf, xf) -> (k,)`` (<= 0);
  ``path_state_inequality(t, x) -> (r,)`` (<= 0); ``path_control_inequality(t, x, u) -> (q,)``.
* Optional vectorised twins for the numpy backend (used for all columns of a batch at once, e.g.
  the finite-difference perturbations): ``batched_dynamics(t, X, U) -> (B, n)`` with ``t`` of
  shape ``(B,)``, ``X`` ``(B, n)``, ``U`` ``(B, m)``; likewise ``batched_running_cost -> (B,)``,
  ``batched_path_state_inequality(t, X) -> (B, r)`` and
  ``batched_path_control_inequality(t, X, U) -> (B, q)``. Rows can sit at different times (the
  final time and switching times are perturbed too). Where a twin is missing the scalar function
  is called once per row.
* ``EventTime.signal(t, x, u, xdot) -> scalar``: the event signal whose first zero crossing on
  the integration grid is t_f (``xdot`` is ``f(t, x, u)`` at the same point, so that e.g. a
  ground force can come from the accelerations); casadi expressions on the casadi backend.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError, closest

BoundsSpec = Mapping[str, tuple[float, float]] | tuple[Sequence[float], Sequence[float]] | None


@dataclass(frozen=True)
class FreeFinalTime:
    """A free final time t_f in [lower, upper] s, starting from ``guess`` (Eq. 24, last entry)."""

    lower: float
    upper: float
    guess: float

    def __post_init__(self) -> None:
        lo, up, g = float(self.lower), float(self.upper), float(self.guess)
        if not (math.isfinite(lo) and math.isfinite(up) and math.isfinite(g)):
            raise MusclesimError(f"FreeFinalTime: bounds and guess must be finite: {self}")
        if not (0.0 < lo <= g <= up):
            raise MusclesimError(
                f"FreeFinalTime: need 0 < lower <= guess <= upper, got lower={lo}, guess={g}, "
                f"upper={up}"
            )


DIRECTIONS = ("falling", "rising")


@dataclass(frozen=True)
class EventTime:
    """A final time t_f defined by an event: the first zero crossing of ``signal``.

    The paper's free final time (Eq. 24, last entry) with a terminal condition such as
    ``F_v(t_f) = 0`` (Eq. 19) lets an SQP iterate move t_f past the first zero; here t_f is
    instead *computed*: the dynamics (Eq. 1) are integrated over the fixed grid of Eq. 22 on
    [0, horizon], and t_f is the first grid step k in which ``signal(t, x, u, xdot)`` changes
    sign, interpolated linearly inside the step: with f_{k-1}, f_k the signal at its two grid
    points, ``s = f_{k-1} / (f_{k-1} - f_k)`` and ``t_f = t_{k-1} + s (t_k - t_{k-1})``.

    At t_f the state (and the running-cost and path-integral states of Eqs. 7-15) is
    interpolated with the same s, ``x_f = x_{k-1} + s (x_k - x_{k-1})``; the terminal cost
    (Eq. 6), the terminal constraints (Eqs. 19-20) and the path-constraint integrals (Eqs. 12-15)
    are taken there, so that integrals stop at the event. J and c remain smooth functions of z
    while the crossing stays in one step and continuous as it moves between steps. A parameter
    vector whose trajectory does not cross on the grid is a failed evaluation (rejected, as a
    failed integration is, by the step-size safeguard of Fig. 1 step 6).

    Parameters:
        signal: ``signal(t, x, u, xdot) -> scalar`` (s, SI units of the state).
        direction: "falling" (from > 0 to <= 0) or "rising" (from < 0 to >= 0).
        horizon: the integration horizon T > 0 (s); it plays the part of t_f in the normalised
            time of the control nodes (Eq. 21), so nodes are spread over [0, T], not [0, t_f].
        horizon_bounds: ``None`` (fixed horizon) or (lower, upper): the horizon T becomes the
            last parameter of z (where a free t_f sits in Eq. 24), within these bounds, starting
            from ``horizon``; it still plays the part of t_f in the normalised node times.
        name: a label for reports.
    """

    signal: Callable[..., Any]
    direction: str = "falling"
    horizon: float = 1.0
    horizon_bounds: tuple[float, float] | None = None
    name: str = "event"

    def __post_init__(self) -> None:
        if not callable(self.signal):
            raise MusclesimError("EventTime: signal must be callable signal(t, x, u, xdot)")
        if self.direction not in DIRECTIONS:
            raise MusclesimError(
                f"EventTime: direction must be 'falling' or 'rising', got '{self.direction}' "
                f"({closest(str(self.direction), DIRECTIONS)})"
            )
        T = float(self.horizon)
        if not (math.isfinite(T) and T > 0):
            raise MusclesimError(f"EventTime: horizon must be finite and > 0, got {T}")
        object.__setattr__(self, "horizon", T)
        if self.horizon_bounds is not None:
            try:
                lo, up = (float(v) for v in self.horizon_bounds)
            except (TypeError, ValueError):
                raise MusclesimError(
                    f"EventTime: horizon_bounds must be (lower, upper), got "
                    f"{self.horizon_bounds!r}"
                ) from None
            if not (math.isfinite(lo) and math.isfinite(up) and 0.0 < lo <= T <= up):
                raise MusclesimError(
                    f"EventTime: need 0 < lower <= horizon <= upper, got lower={lo}, "
                    f"horizon={T}, upper={up}"
                )
            object.__setattr__(self, "horizon_bounds", (lo, up))

    def __repr__(self) -> str:
        """Stable across processes (the signal by name, not address): checkpoint headers."""
        sig = getattr(self.signal, "__qualname__", type(self.signal).__name__)
        return (f"EventTime(signal={sig}, direction={self.direction!r}, horizon={self.horizon!r}, "
                f"horizon_bounds={self.horizon_bounds!r}, name={self.name!r})")

    @property
    def free_horizon(self) -> bool:
        """Whether the horizon T is a parameter of the optimisation (last entry of z)."""
        return self.horizon_bounds is not None


@dataclass(frozen=True)
class Problem:
    """An optimal control problem (Eqs. 1-6); see the module docstring for the call signatures."""

    dynamics: Callable[..., Any]
    x0: Sequence[float] | np.ndarray
    state_names: Sequence[str]
    control_names: Sequence[str]
    final_time: float | FreeFinalTime | EventTime = 1.0
    terminal_cost: Callable[..., Any] | None = None
    running_cost: Callable[..., Any] | None = None
    terminal_equality: Callable[..., Any] | None = None
    terminal_inequality: Callable[..., Any] | None = None
    path_state_inequality: Callable[..., Any] | None = None
    path_control_inequality: Callable[..., Any] | None = None
    control_bounds: BoundsSpec = None
    backend: str = "numpy"
    batched_dynamics: Callable[..., Any] | None = None
    batched_running_cost: Callable[..., Any] | None = None
    batched_path_state_inequality: Callable[..., Any] | None = None
    batched_path_control_inequality: Callable[..., Any] | None = None
    name: str = "problem"
    _lower: np.ndarray = field(init=False, repr=False, compare=False)
    _upper: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        states = tuple(str(s) for s in self.state_names)
        controls = tuple(str(c) for c in self.control_names)
        for kind, names in (("state", states), ("control", controls)):
            if not names:
                raise MusclesimError(f"Problem '{self.name}': at least one {kind} name is needed")
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise MusclesimError(f"Problem '{self.name}': duplicate {kind} names {dup}")
        set_(self, "state_names", states)
        set_(self, "control_names", controls)
        x0 = np.array(self.x0, dtype=float).reshape(-1)
        if x0.size != len(states):
            raise MusclesimError(
                f"Problem '{self.name}': x0 has {x0.size} entries but {len(states)} state names "
                f"were given {list(states)}"
            )
        if not np.all(np.isfinite(x0)):
            raise MusclesimError(f"Problem '{self.name}': x0 must be finite, got {x0}")
        x0.setflags(write=False)
        set_(self, "x0", x0)
        if not isinstance(self.final_time, (FreeFinalTime, EventTime)):
            tf = float(self.final_time)
            if not (math.isfinite(tf) and tf > 0):
                raise MusclesimError(f"Problem '{self.name}': final_time must be > 0, got {tf}")
            set_(self, "final_time", tf)
        if self.backend not in ("numpy", "casadi"):
            raise MusclesimError(
                f"Problem '{self.name}': backend must be 'numpy' or 'casadi', got "
                f"'{self.backend}' ({closest(self.backend, ['numpy', 'casadi'])})"
            )
        if not callable(self.dynamics):
            raise MusclesimError(f"Problem '{self.name}': dynamics must be callable f(t, x, u)")
        lower, upper = self._parse_bounds(controls)
        set_(self, "_lower", lower)
        set_(self, "_upper", upper)

    def _parse_bounds(self, controls: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        m = len(controls)
        lower = np.full(m, -np.inf)
        upper = np.full(m, np.inf)
        spec = self.control_bounds
        if spec is None:
            pass
        elif isinstance(spec, Mapping):
            for key, value in spec.items():
                if key not in controls:
                    raise MusclesimError(
                        f"Problem '{self.name}': control_bounds names unknown control '{key}'; "
                        f"valid: {', '.join(controls)} ({closest(key, controls)})"
                    )
                try:
                    lo, up = value
                except (TypeError, ValueError):
                    raise MusclesimError(
                        f"Problem '{self.name}': control_bounds['{key}'] must be (lower, upper), "
                        f"got {value!r}"
                    ) from None
                i = controls.index(key)
                lower[i], upper[i] = float(lo), float(up)
        else:
            try:
                lo, up = spec
                lower = np.broadcast_to(np.asarray(lo, float), (m,)).copy()
                upper = np.broadcast_to(np.asarray(up, float), (m,)).copy()
            except (TypeError, ValueError):
                raise MusclesimError(
                    f"Problem '{self.name}': control_bounds must be a mapping name -> (lower, "
                    f"upper) or a pair of arrays of length {m}"
                ) from None
        bad = [controls[i] for i in range(m) if not lower[i] < upper[i]]
        if bad:
            raise MusclesimError(f"Problem '{self.name}': control bounds need lower < upper: {bad}")
        lower.setflags(write=False)
        upper.setflags(write=False)
        return lower, upper

    # --- derived quantities -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of states (Eq. 1)."""
        return len(self.state_names)

    @property
    def m(self) -> int:
        """Number of controls (Eq. 1)."""
        return len(self.control_names)

    @property
    def free_final_time(self) -> bool:
        """Whether t_f is a parameter of the optimisation (Eq. 24)."""
        return isinstance(self.final_time, FreeFinalTime)

    @property
    def event(self) -> EventTime | None:
        """The event that defines t_f (:class:`EventTime`), or None."""
        return self.final_time if isinstance(self.final_time, EventTime) else None

    @property
    def control_lower(self) -> np.ndarray:
        """Lower control bounds, in the order of ``control_names``."""
        return self._lower

    @property
    def control_upper(self) -> np.ndarray:
        """Upper control bounds, in the order of ``control_names``."""
        return self._upper

    def state_index(self, name: str) -> int:
        """Index of a state by name, with a suggestion when the name is unknown."""
        if name not in self.state_names:
            raise MusclesimError(
                f"Problem '{self.name}': unknown state '{name}'; {closest(name, self.state_names)}"
            )
        return self.state_names.index(name)

    def control_index(self, name: str) -> int:
        """Index of a control by name, with a suggestion when the name is unknown."""
        if name not in self.control_names:
            raise MusclesimError(
                f"Problem '{self.name}': unknown control '{name}'; "
                f"{closest(name, self.control_names)}"
            )
        return self.control_names.index(name)
