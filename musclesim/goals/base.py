"""The common frame of every goal: one integrand L(t, x, u) of Eq. 6, J = phi + int L dt.

A goal is built from a :class:`~musclesim.model.model.Model` and evaluates

* ``rate(t, x, u, xp=NP)``: the integrand. ``xp`` is the array namespace of
  :mod:`musclesim.model.backend`: ``NP`` for numbers (x of shape (nx,) gives a scalar; x of
  shape (B, nx) gives (B,)), ``CA`` for the exact casadi expression (x, u casadi columns of
  shape (nx, 1), (nu, 1), SX or MX), ``smooth_casadi(factor)`` for the smoothed casadi
  expression (every kink of the goal and of the model functions it calls replaced by its C2
  version of width factor x the documented width), the form direct collocation with exact
  Hessians needs.
* ``batched(t, X, U)``: the numpy integrand of B rows at once, ``t`` (B,), X (B, nx), U (B, nu)
  -> (B,) (the ``batched_running_cost`` twin of :class:`musclesim.ocp.problem.Problem`).
* ``parts(t, x, u)``: its components (numpy), a dict of arrays, e.g. per muscle.

**Which backend** (our choice): :func:`running_cost` returns one callable that *detects*
casadi arguments: when ``x`` is a casadi object it builds the expression with the goal's own
namespace (:meth:`Goal.namespace`: ``CA``, or ``smooth_casadi(goal.smoothing)`` when the goal
was built with ``smoothing=factor``), otherwise it returns a float. So the same callable serves a
numpy-backend Problem (shooting on numbers) and a casadi-backend Problem (shooting on the
compiled twin, or collocation). The smoothing of a goal should match the model twin the
problem integrates: ``model.smoothed(f)`` with ``smoothing=f``, ``model.symbolic`` with None.

**Both legs** (our rule, the same for every goal): the model's actuators are one leg and
``model.legs`` (2 for the jumper, assets/README.md §3) doubles their forces in Eq. 29, so every
sum over muscles counts every actuator of the body: it is ``model.legs`` times the sum over the
model's muscles (both legs do the same thing). For the metabolic rate this is what makes it the
whole body's muscle energy rate in W.

**Combining goals.** ``0.5 * MetabolicEnergy(model) + ForceRate(model)`` is a :class:`Sum` of
:class:`Weighted` goals; each term keeps its own smoothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..errors import MusclesimError
from ..model.backend import CA, NP, smooth_casadi


def is_casadi(value: Any) -> bool:
    """Whether ``value`` is a casadi object (SX, MX, DM)."""
    return type(value).__module__.split(".")[0] == "casadi"


def is_numpy(xp: Any) -> bool:
    """Whether the namespace ``xp`` evaluates numbers (``NP``) rather than casadi expressions."""
    return getattr(xp, "name", "numpy") == "numpy"


def muscle_sum(values: Any, xp: Any) -> Any:
    """Sum over the muscles: the last axis of a numpy array, the rows of a casadi column."""
    if is_numpy(xp):
        return np.sum(values, axis=-1)
    import casadi as ca

    return ca.sum1(values)


def take(x: Any, sl: slice, xp: Any) -> Any:
    """The entries ``sl`` of a state or control vector: x[..., sl] (numpy), x[sl] (casadi)."""
    return x[..., sl] if is_numpy(xp) else x[sl]


def as_input(v: Any, xp: Any) -> Any:
    """A state/control argument in the namespace's type (float array or casadi object)."""
    if is_numpy(xp):
        if is_casadi(v):
            raise MusclesimError("a goal evaluated with xp=NP got a casadi argument; use the "
                                 "casadi namespace (CA, smooth_casadi) or running_cost()")
        return np.asarray(v, dtype=float)
    if is_casadi(v):
        return v
    import casadi as ca

    return ca.DM(np.asarray(v, dtype=float).reshape(-1, 1))


def finite_positive(value: Any) -> float | None:
    """``value`` as a float if it is a finite number > 0, else None."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) and f > 0.0 else None


def check_smoothing(smoothing: float | None, where: str) -> float | None:
    """None (exact) or a finite factor > 0 (MusclesimError otherwise)."""
    if smoothing is None:
        return None
    f = finite_positive(smoothing)
    if f is None:
        raise MusclesimError(f"{where}: smoothing must be None (exact) or a factor > 0, got "
                             f"{smoothing!r}; valid: None or a finite number > 0 (1 = the "
                             "documented widths)")
    return f


def path_state(model: Any, x: Any, xp: Any) -> tuple[Any, Any, Any, Any, Any]:
    """(a, F_T, l_MT, v_MT, xp-ready x) of state(s) x: activations, tendon forces,
    musculotendon lengths and lengthening speeds v_MT = -r q_dot, the inputs of Eq. 30.

    numpy: x (nx,) -> arrays (n,); x (B, nx) -> (B, n) (paths row by row, Pinocchio).
    casadi: x (nx, 1) -> columns (n, 1), paths from the casadi twin's ``path(q)``.
    """
    s = model.slices
    if is_numpy(xp):
        x = np.asarray(x, dtype=float)
        q, qd = x[..., s["q"]], x[..., s["qdot"]]
        if x.ndim == 1:
            kin = model.paths.kinematics(q)
            l_mt, v_mt = kin.length, -kin.moment_arms @ qd
        else:
            rows = x.reshape(-1, x.shape[-1])
            l_mt = np.empty((rows.shape[0], model.n_muscles))
            v_mt = np.empty_like(l_mt)
            for b, (qb, qdb) in enumerate(zip(q.reshape(-1, model.nq), qd.reshape(-1, model.nq),
                                              strict=True)):
                kin = model.paths.kinematics(qb)
                l_mt[b], v_mt[b] = kin.length, -kin.moment_arms @ qdb
            l_mt = l_mt.reshape(*x.shape[:-1], model.n_muscles)
            v_mt = v_mt.reshape(l_mt.shape)
        return x[..., s["activation"]], x[..., s["tendon_force"]], l_mt, v_mt, x
    q, qd = x[s["q"]], x[s["qdot"]]
    l_mt, r = model.symbolic.path(q)
    return x[s["activation"]], x[s["tendon_force"]], l_mt, -(r @ qd), x


class Goal:
    """An integrand L(t, x, u) of Eq. 6 (module docstring). Subclasses implement :meth:`rate`
    and, where the integrand has components, :meth:`parts`."""

    #: a short label (used by :class:`Sum` to name its parts)
    name: str = "goal"
    #: the unit of :meth:`rate`
    unit: str = ""
    #: numpy scalars and arrays defer to our operators (``np.float64(0.5) * goal``)
    __array_ufunc__ = None

    def __init__(self, model: Any, *, smoothing: float | None = None) -> None:
        self.model = model
        self.smoothing = check_smoothing(smoothing, type(self).__name__)

    # --- evaluation -------------------------------------------------------------------------
    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        """The integrand L(t, x, u) in :attr:`unit` (module docstring for ``xp``)."""
        raise NotImplementedError

    def batched(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The numpy integrand of B rows: t (B,), X (B, nx), U (B, nu) -> (B,)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        U = np.atleast_2d(np.asarray(U, dtype=float))
        t = np.broadcast_to(np.asarray(t, dtype=float), (X.shape[0],))
        return np.asarray(self.rate(t, X, U, NP), dtype=float).reshape(X.shape[0])

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        """The components of the integrand (numpy); here just ``{"total": rate}``."""
        return {"total": np.asarray(self.rate(t, x, u, NP), dtype=float)}

    def namespace(self) -> SimpleNamespace:
        """The casadi namespace this goal builds its expression with: ``CA`` (exact) or
        ``smooth_casadi(smoothing)``."""
        return CA if self.smoothing is None else smooth_casadi(self.smoothing)

    def symbolic_rate(self, t: Any, x: Any, u: Any) -> Any:
        """The casadi expression of the integrand with the goal's own namespace."""
        return self.rate(t, x, u, self.namespace())

    def running_cost(self, weight: float = 1.0) -> Callable[[Any, Any, Any], Any]:
        """``running_cost(t, x, u)`` for :class:`~musclesim.ocp.problem.Problem`
        (:func:`running_cost`)."""
        return running_cost(self, weight)

    # --- algebra ----------------------------------------------------------------------------
    def __mul__(self, weight: float) -> Goal:
        return Weighted(self, weight)

    __rmul__ = __mul__

    def __add__(self, other: Goal) -> Goal:
        if isinstance(other, (int, float)) and other == 0:
            return self
        if not isinstance(other, Goal):
            return NotImplemented
        return Sum([self, other])

    def __radd__(self, other: Any) -> Goal:
        if isinstance(other, (int, float)) and other == 0:  # sum([...]) starts at 0
            return self
        return NotImplemented

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, smoothing={self.smoothing!r})"


def _weight(weight: Any, where: str) -> float:
    try:
        w = float(weight)
    except (TypeError, ValueError):
        w = float("nan")
    if not math.isfinite(w):
        raise MusclesimError(f"{where}: weight must be a finite number, got {weight!r}")
    return w


class Weighted(Goal):
    """``weight * goal``: the same integrand scaled by a finite number (unit: the goal's)."""

    def __init__(self, goal: Goal, weight: float) -> None:
        if not isinstance(goal, Goal):
            raise MusclesimError(f"Weighted: expected a Goal, got {type(goal).__name__}")
        w = _weight(weight, "Weighted")
        if isinstance(goal, Weighted):  # w * (v * g) = (w v) * g
            goal, w = goal.goal, w * goal.weight
        self.goal, self.weight = goal, w
        self.model, self.smoothing = goal.model, goal.smoothing
        self.name, self.unit = f"{w:g}*{goal.name}", goal.unit

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        return self.weight * self.goal.rate(t, x, u, xp)

    def batched(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self.weight * self.goal.batched(t, X, U)

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        return {k: self.weight * v for k, v in self.goal.parts(t, x, u).items()}

    def symbolic_rate(self, t: Any, x: Any, u: Any) -> Any:
        return self.weight * self.goal.symbolic_rate(t, x, u)


class Sum(Goal):
    """The sum of goals (each possibly :class:`Weighted`); parts are the terms' rates by name.
    The unit is the terms' (their weights carry any conversion)."""

    def __init__(self, terms: Sequence[Goal]) -> None:
        flat: list[Goal] = []
        for g in terms:
            if not isinstance(g, Goal):
                raise MusclesimError(f"Sum: every term must be a Goal, got {type(g).__name__}")
            flat.extend(g.terms if isinstance(g, Sum) else [g])
        if not flat:
            raise MusclesimError("Sum: at least one goal is needed")
        self.terms = tuple(flat)
        self.model, self.smoothing = flat[0].model, None
        self.name = " + ".join(g.name for g in flat)
        units = {g.unit for g in flat}
        self.unit = units.pop() if len(units) == 1 else "mixed (see the terms)"

    def rate(self, t: Any, x: Any, u: Any, xp: Any = NP) -> Any:
        total = self.terms[0].rate(t, x, u, xp)
        for g in self.terms[1:]:
            total = total + g.rate(t, x, u, xp)
        return total

    def batched(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return sum((g.batched(t, X, U) for g in self.terms[1:]), self.terms[0].batched(t, X, U))

    def parts(self, t: Any, x: Any, u: Any) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for i, g in enumerate(self.terms):
            key = g.name if g.name not in out else f"{g.name}#{i}"
            out[key] = np.asarray(g.rate(t, x, u, NP), dtype=float)
        return out

    def symbolic_rate(self, t: Any, x: Any, u: Any) -> Any:
        total = self.terms[0].symbolic_rate(t, x, u)
        for g in self.terms[1:]:
            total = total + g.symbolic_rate(t, x, u)
        return total

    def __add__(self, other: Goal) -> Goal:
        if isinstance(other, (int, float)) and other == 0:
            return self
        if not isinstance(other, Goal):
            return NotImplemented
        return Sum([*self.terms, other])


def running_cost(goal: Goal, weight: float = 1.0) -> Callable[[Any, Any, Any], Any]:
    """The ``running_cost(t, x, u)`` a :class:`~musclesim.ocp.problem.Problem` takes:
    ``weight * goal`` on either backend. With casadi arguments (the casadi backend: shooting
    on the twin, collocation) it returns the goal's casadi expression built with
    :meth:`Goal.namespace` (exact or smoothed as the goal was built); with numbers a float."""
    if not isinstance(goal, Goal):
        raise MusclesimError(f"running_cost: expected a Goal, got {type(goal).__name__}")
    w = _weight(weight, "running_cost")

    def L(t: Any, x: Any, u: Any) -> Any:
        if is_casadi(x) or is_casadi(u) or is_casadi(t):
            return w * goal.symbolic_rate(t, as_input(x, CA), as_input(u, CA))
        return w * float(goal.rate(float(t), x, u, NP))

    L.__qualname__ = f"running_cost[{goal.name}]"
    return L


def batched_running_cost(goal: Goal, weight: float = 1.0) -> Callable[..., np.ndarray]:
    """The numpy ``batched_running_cost(t, X, U) -> (B,)`` twin of :func:`running_cost`."""
    w = _weight(weight, "batched_running_cost")

    def LB(t: np.ndarray, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return w * goal.batched(t, X, U)

    LB.__qualname__ = f"batched_running_cost[{goal.name}]"
    return LB


def cost_terms(goal: Goal, weight: float = 1.0) -> dict[str, Callable[..., Any]]:
    """``{"running_cost": ..., "batched_running_cost": ...}``, to pass as ``Problem(...,
    **cost_terms(goal))``."""
    return {"running_cost": running_cost(goal, weight),
            "batched_running_cost": batched_running_cost(goal, weight)}
