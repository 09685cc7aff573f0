"""Tracking: the weighted squared error of chosen signals against a reference in time,

    L(t, x, u) = sum_k w_k (s_k(x, u) - r_k(t))^2       [w] x [signal]^2,

with s_k a state (``"q/knee"``, ``"tendon_force/VAS"``, ...) or a control
(``"excitation/SOL"``) by name and r_k the reference, interpolated linearly in time between
its samples and held at its end values outside them (t clamped to [t_0, t_N]).

**Backends.** numpy: ``np.interp``. casadi: a casadi ``interpolant`` ("linear") of the same
samples, so the reference stays differentiable when t is a symbol (collocation with a free
final time, where t = tau t_f). Its derivative in t is piecewise constant, with kinks at the
knots and at the clamp; smoothing does not change that (the integrand is smooth in x and u,
piecewise linear in t between knots, so its second derivative in t is 0 there). Sample the
reference finely, or on the mesh, if the kinks matter; at fixed numeric times both backends
give the same value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import MusclesimError, closest
from ..model.backend import NP
from ..trajectory import Trajectory
from .base import Goal, is_casadi, is_numpy


class Tracking(Goal):
    """sum_k w_k (s_k - r_k(t))^2 (module docstring).

    Parameters
    ----------
    model : Model
    weights : mapping signal name -> weight >= 0, or a sequence of names (weight 1 each)
    reference : a :class:`~musclesim.trajectory.Trajectory` (its columns by name, its t), or
        an array (N,) / (N, k) of values in the order of ``weights`` with ``time``
    time : sample times (N,), strictly increasing [s] (only with an array reference)
    """

    name = "tracking"

    def __init__(self, model: Any, weights: Mapping[str, float] | Sequence[str],
                 reference: Trajectory | np.ndarray, *, time: Any = None) -> None:
        super().__init__(model)
        if isinstance(weights, str):
            weights = [weights]
        items = (list(weights.items()) if isinstance(weights, Mapping)
                 else [(n, 1.0) for n in weights])
        if not items:
            raise MusclesimError("Tracking: at least one signal name is needed; valid: "
                                 + ", ".join(model.state_names + model.control_names))
        valid = tuple(model.state_names) + tuple(model.control_names)
        self.names: tuple[str, ...] = tuple(str(n) for n, _ in items)
        cols = []
        for n in self.names:
            if n not in valid:
                raise MusclesimError(f"Tracking: unknown signal '{n}' ({closest(n, valid)}); "
                                     "valid: " + ", ".join(valid))
            if n in model.state_names:
                cols.append(("x", model.state_names.index(n)))
            else:
                cols.append(("u", model.control_names.index(n)))
        if len(set(self.names)) != len(self.names):
            raise MusclesimError(f"Tracking: a signal is named twice in {list(self.names)}")
        w = []
        for n, v in items:
            try:
                f = float(v)
            except (TypeError, ValueError):
                f = float("nan")
            if not (math.isfinite(f) and f >= 0.0):
                raise MusclesimError(f"Tracking: weight of '{n}' is {v!r}; valid: a finite "
                                     "number >= 0")
            w.append(f)
        self.weights = np.array(w)
        self._cols = cols
        self.time, self.values = self._reference(reference, time)
        self.unit = "weighted (signal unit)^2"
        self._ca_interp = None

    def _reference(self, reference: Any, time: Any) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(reference, Trajectory):
            if time is not None:
                raise MusclesimError("Tracking: 'time' is taken from the Trajectory; pass it "
                                     "only with an array reference")
            missing = [n for n in self.names if n not in reference.state_names
                       and n not in reference.control_names]
            if missing:
                raise MusclesimError(f"Tracking: the reference trajectory has no signal "
                                     f"{', '.join(repr(m) for m in missing)}; valid: "
                                     + ", ".join(reference.state_names + reference.control_names))
            t = np.asarray(reference.t, dtype=float)
            vals = np.column_stack([np.asarray(reference[n], dtype=float) for n in self.names])
        else:
            if time is None:
                raise MusclesimError("Tracking: an array reference needs its sample times "
                                     "'time' (N,)")
            t = np.asarray(time, dtype=float).reshape(-1)
            vals = np.asarray(reference, dtype=float)
            vals = vals.reshape(-1, 1) if vals.ndim == 1 else vals
            if vals.shape != (t.size, len(self.names)):
                raise MusclesimError(f"Tracking: reference has shape {vals.shape}, expected "
                                     f"({t.size}, {len(self.names)}): one column per signal "
                                     f"{list(self.names)}, one row per time")
        if t.size < 2 or not np.all(np.diff(t) > 0):
            raise MusclesimError("Tracking: the reference needs at least 2 samples at strictly "
                                 "increasing times")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(vals))):
            raise MusclesimError("Tracking: the reference times and values must be finite")
        t.setflags(write=False)
        vals.setflags(write=False)
        return t, vals

    def reference_at(self, t: Any, xp: Any = NP) -> Any:
        """r(t): (k,) numpy for a scalar t, (B, k) for t of shape (B,); a casadi column (k, 1)
        otherwise. t is clamped to the sampled interval."""
        if is_numpy(xp) and not is_casadi(t):
            tt = np.asarray(t, dtype=float)
            out = np.stack([np.interp(tt, self.time, self.values[:, k])
                            for k in range(len(self.names))], axis=-1)
            return out
        import casadi as ca

        if self._ca_interp is None:
            self._ca_interp = ca.interpolant("reference", "linear", [self.time],
                                             self.values.ravel())
        tc = ca.fmin(ca.fmax(t, float(self.time[0])), float(self.time[-1]))
        return self._ca_interp(tc)

    def _signals(self, x: Any, u: Any, xp: Any) -> Any:
        if is_numpy(xp):
            x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
            return np.stack([(x if src == "x" else u)[..., i] for src, i in self._cols], axis=-1)
        import casadi as ca

        return ca.vertcat(*[(x if src == "x" else u)[i] for src, i in self._cols])

    def errors(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """s_k - r_k(t), per signal."""
        return self._signals(x, u, xp) - self.reference_at(t, xp)

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """sum_k w_k (s_k - r_k(t))^2."""
        e = self.errors(t, x, u, xp)
        if is_numpy(xp):
            return np.sum(self.weights * e * e, axis=-1)
        import casadi as ca

        return ca.sum1(self.weights * e * e)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """w_k e_k^2 by signal name."""
        e = np.asarray(self.errors(t, x, u, NP), dtype=float)
        return {n: self.weights[k] * e[..., k] ** 2 for k, n in enumerate(self.names)}
