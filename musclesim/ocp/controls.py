"""Control parameterisations in normalised time tau = t/t_f (Eqs. 21, 23, 24).

* :class:`NodalControls` -- ``w`` nodal points per control, uniformly spaced in tau, either linearly
  interpolated (Eq. 23; nodes at tau_j = j/(w-1)) or piecewise constant (``w`` equal intervals).
  Controls at the integration stage times are a fixed linear map of the nodal values: the weight
  matrix is computed once (:meth:`NodalControls.stage_weights`) and every evaluation is a matrix
  product, on numpy arrays and on casadi symbols alike.
* :class:`SwitchingControls` -- bang-bang controls: each control alternates between its bounds and
  the parameters are the switching times (in tau). The order of all switches (of all controls) is
  fixed: switch ``j`` of every control comes before switch ``j+1`` of any control, controls taken
  in their declared order; coincident switches are allowed (arcs of zero length), so the
  optimiser can merge them but not reorder them. The switching times are kept ordered by the
  linear constraints ``s_e - s_{e+1} <= 0``. Each arc is integrated with the same number of
  fixed steps (of length arc/steps), so z -> J is smooth in the switching times.

The parameter vector is ``z = [a_1 ... a_m, t_f]`` (Eq. 24), with ``a_k`` the ``w`` nodal values
of control ``k`` (or, for switching, ``z = [s_1 ... s_E, t_f]``); ``t_f`` is present only when
the final time is free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from musclesim.errors import MusclesimError

_EDGE = 1e-9  # stage fractions are nudged this far into the step to pick the interval it lies in


@dataclass(frozen=True)
class NodalControls:
    """``nodes`` nodal points per control, ``kind`` "linear" (Eq. 23) or "constant"."""

    kind: str
    nodes: int
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        if self.kind not in ("linear", "constant"):
            raise MusclesimError(f"nodal parameterisation must be linear or constant: {self.kind}")
        need = 2 if self.kind == "linear" else 1
        if int(self.nodes) < need:
            raise MusclesimError(f"{self.kind} controls need nodes >= {need}, got {self.nodes}")

    @property
    def m(self) -> int:
        return int(self.lower.size)

    @property
    def n_params(self) -> int:
        """Number of control parameters, m * w."""
        return self.m * int(self.nodes)

    @property
    def intervals(self) -> int:
        """Number of intervals on which the control is one polynomial piece."""
        return self.nodes - 1 if self.kind == "linear" else self.nodes

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the parameters: each nodal value within its control's bounds."""
        w = int(self.nodes)
        return np.repeat(self.lower, w), np.repeat(self.upper, w)

    def guess(self) -> np.ndarray:
        """Default initial guess: mid-range, or 0 clipped into the bounds when a bound is open."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        mid = np.clip(np.zeros(self.m), self.lower, self.upper)
        mid[finite] = 0.5 * (self.lower[finite] + self.upper[finite])
        return np.repeat(mid, int(self.nodes))

    def weights(self, tau: np.ndarray) -> np.ndarray:
        """Matrix W with ``u_k(tau_i) = sum_j W[i, j] a_k[j]`` (one row per entry of tau).

        Piecewise-constant controls are right-continuous (interval j is [j/w, (j+1)/w)).
        """
        tau = np.clip(np.asarray(tau, float).reshape(-1), 0.0, 1.0)
        w = int(self.nodes)
        W = np.zeros((tau.size, w))
        rows = np.arange(tau.size)
        if self.kind == "linear":
            pos = tau * (w - 1)
            j = np.minimum(np.floor(pos).astype(int), w - 2)
            frac = pos - j
            W[rows, j] = 1.0 - frac
            W[rows, j + 1] = frac
        else:
            j = np.minimum(np.floor(tau * w).astype(int), w - 1)
            W[rows, j] = 1.0
        return W

    def stage_weights(self, steps: int, fractions: tuple[float, ...]) -> np.ndarray:
        """Weights at every stage of every step of a uniform grid of ``steps`` steps on [0, 1].

        Row ``i*S + s`` is the control at tau = (i + c_s)/steps. Stage fractions at the ends of a
        step are nudged inside it, so piecewise-constant controls take the value of the interval
        the step lies in.
        """
        c = np.asarray(fractions, float)
        if self.kind == "constant":
            c = np.clip(c, _EDGE, 1.0 - _EDGE)
        tau = (np.arange(steps)[:, None] + c[None, :]).reshape(-1) / steps
        return self.weights(tau)

    def grid_weights(self, steps: int) -> np.ndarray:
        """Weights at the grid points tau_i = i/steps, i = 0..steps (right-continuous)."""
        return self.weights(np.arange(steps + 1) / steps)

    def values(self, a: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Control values at normalised times ``tau``: shape (len(tau), m)."""
        A = np.asarray(a, float).reshape(self.m, int(self.nodes)).T
        return self.weights(tau) @ A


@dataclass(frozen=True)
class SwitchingControls:
    """Bang-bang controls with ``switches`` switching times per control (see module docstring).

    ``first_upper[k]`` says whether control ``k`` starts at its upper bound.
    """

    switches: int
    lower: np.ndarray
    upper: np.ndarray
    first_upper: tuple[bool, ...]
    events: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        if int(self.switches) < 1:
            raise MusclesimError(f"switching controls need switches >= 1, got {self.switches}")
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise MusclesimError(
                "switching (bang-bang) controls need finite control_bounds for every control"
            )
        if len(self.first_upper) != self.lower.size:
            raise MusclesimError("first_upper must have one entry per control")
        m = int(self.lower.size)
        events = tuple(k for _ in range(int(self.switches)) for k in range(m))
        object.__setattr__(self, "events", events)

    @property
    def m(self) -> int:
        return int(self.lower.size)

    @property
    def n_params(self) -> int:
        """Number of switching times E = m * switches."""
        return len(self.events)

    @property
    def arcs(self) -> int:
        """Number of arcs E + 1."""
        return self.n_params + 1

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Switching times lie in [0, 1] (normalised time)."""
        return np.zeros(self.n_params), np.ones(self.n_params)

    def guess(self) -> np.ndarray:
        """Default guess: switches evenly spread over [0, 1]."""
        return (np.arange(self.n_params) + 1.0) / (self.n_params + 1.0)

    def arc_levels(self) -> np.ndarray:
        """Control values on each arc, shape (arcs, m)."""
        up = np.array(self.first_upper, bool)
        levels = np.empty((self.arcs, self.m))
        for a in range(self.arcs):
            levels[a] = np.where(up, self.upper, self.lower)
            if a < self.n_params:
                k = self.events[a]
                up[k] = not up[k]
        return levels

    def ordering(self) -> np.ndarray:
        """Matrix A of the linear constraints A s <= 0 that keep the switches ordered."""
        E = self.n_params
        A = np.zeros((max(E - 1, 0), E))
        for e in range(E - 1):
            A[e, e], A[e, e + 1] = 1.0, -1.0
        return A

    def values(self, s: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Control values at normalised times ``tau``: shape (len(tau), m)."""
        tau = np.asarray(tau, float).reshape(-1)
        arc = np.searchsorted(np.asarray(s, float), tau, side="right")
        return self.arc_levels()[arc]




@dataclass(frozen=True)
class PulseControls:
    """Bang-bang controls with one pulse each: control ``k`` takes its other bound inside the
    window [on_k, off_k] of normalised time and its first level outside it.

    The parameters are ``z = [on_1, off_1, ..., on_m, off_m]`` (in tau, within [0, 1]), kept in
    order per control by ``on_k - off_k <= 0``; unlike :class:`SwitchingControls` the windows of
    different controls are independent, so any activation order can be reached. On the fixed
    uniform grid a step's control is the bang-bang value *averaged over the step* (the fraction
    of the step inside the window), which keeps z -> J continuous in the switching times without
    moving grid points. ``first_upper[k]``: control ``k`` is at its upper bound outside its window.
    """

    lower: np.ndarray
    upper: np.ndarray
    first_upper: tuple[bool, ...]

    def __post_init__(self) -> None:
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise MusclesimError(
                "pulse (bang-bang) controls need finite control_bounds for every control"
            )
        if len(self.first_upper) != self.lower.size:
            raise MusclesimError("first_upper must have one entry per control")

    @property
    def m(self) -> int:
        return int(self.lower.size)

    @property
    def n_params(self) -> int:
        """Two times (on, off) per control."""
        return 2 * self.m

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Window edges lie in [0, 1] (normalised time)."""
        return np.zeros(self.n_params), np.ones(self.n_params)

    def guess(self) -> np.ndarray:
        """Default guess: every window over the middle half of the horizon."""
        return np.tile([0.25, 0.75], self.m)

    def ordering(self) -> np.ndarray:
        """Matrix A of the linear constraints A s <= 0: on_k <= off_k."""
        A = np.zeros((self.m, self.n_params))
        for k in range(self.m):
            A[k, 2 * k], A[k, 2 * k + 1] = 1.0, -1.0
        return A

    def values(self, s: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Control values at normalised times ``tau`` (pointwise, not step-averaged)."""
        tau = np.asarray(tau, float).reshape(-1)
        s = np.asarray(s, float)
        out = np.empty((tau.size, self.m))
        for k in range(self.m):
            inside = (tau >= s[2 * k]) & (tau < s[2 * k + 1])
            first = self.upper[k] if self.first_upper[k] else self.lower[k]
            other = self.lower[k] if self.first_upper[k] else self.upper[k]
            out[:, k] = np.where(inside, other, first)
        return out


Parameterization = NodalControls | SwitchingControls | PulseControls
