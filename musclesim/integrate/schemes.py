"""Fixed-step integration schemes for the forward integration of Eq. 22 (Fig. 1, step 3).

A scheme advances ``y' = f(t, y, u)`` by one step of length ``h``. The same grid is used for every
evaluation of the shooting map (and every finite-difference perturbation), so that z -> J is a
smooth function of the parameters z (Eq. 24), which finite differences and SQP rely on.

The protocol is deliberately small so that a scheme written once works on numpy arrays and on
casadi symbols:

* ``stage_fractions``: where inside the step (as fractions of ``h``, in [0, 1]) the control is
  needed. The shooting code evaluates the control parameterisation there once, ahead of time, by a
  fixed linear map of the nodal values (see :mod:`musclesim.ocp.controls`), and passes the values
  as ``u_stages`` (same order).
* ``step(f, t, x, u_stages, h, xp)``: return the state after one step. Write it with plain
  arithmetic (``+``, ``*``, ``/``) on ``x``, ``h`` and the values returned by ``f``; use ``xp``
  (a :class:`ArrayNamespace`) for anything else, e.g. a linear solve in a semi-implicit scheme.

Shapes. States are column-stacked: ``x`` is ``(n, B)`` on the numpy backend (B evaluations
integrated side by side, e.g. the finite-difference perturbations) and ``(n, 1)`` on the casadi
backend. ``t`` and ``h`` are scalars or ``(1, B)`` rows (they differ between columns when the final
time or a switching time is perturbed); ``u_stages[s]`` is ``(m, B)``. ``f(t, x, u)`` returns an
array shaped like ``x``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from musclesim.errors import MusclesimError, closest

RHS = Callable[[Any, Any, Any], Any]


@dataclass(frozen=True)
class ArrayNamespace:
    """The few non-arithmetic operations a scheme may need, for one backend.

    Attributes: ``name`` ("numpy" or "casadi"); ``solve(A, b)`` solves a linear system
    (numpy: ``A`` is ``(n, n)`` and ``b`` is ``(n, k)``); ``module`` is the raw module.
    """

    name: str
    solve: Callable[[Any, Any], Any]
    module: Any


def numpy_namespace() -> ArrayNamespace:
    """Array namespace of the numpy backend."""
    import numpy as np

    return ArrayNamespace(name="numpy", solve=np.linalg.solve, module=np)


def casadi_namespace() -> ArrayNamespace:
    """Array namespace of the casadi backend (symbols SX/MX)."""
    import casadi as ca

    return ArrayNamespace(name="casadi", solve=ca.solve, module=ca)


@runtime_checkable
class FixedStepScheme(Protocol):
    """One step of a fixed-step integrator (see the module docstring for the contract)."""

    name: str
    stage_fractions: tuple[float, ...]

    def step(
        self, f: RHS, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: ArrayNamespace
    ) -> Any:
        """Advance ``x`` from ``t`` to ``t + h``."""
        ...


@dataclass(frozen=True)
class ExplicitEuler:
    """First-order explicit Euler: x + h f(t, x, u(t))."""

    name: str = "euler"
    stage_fractions: tuple[float, ...] = (0.0,)

    def step(self, f: RHS, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: ArrayNamespace):
        return x + h * f(t, x, u_stages[0])


@dataclass(frozen=True)
class Heun:
    """Second-order Heun (explicit trapezoid)."""

    name: str = "heun"
    stage_fractions: tuple[float, ...] = (0.0, 1.0)

    def step(self, f: RHS, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: ArrayNamespace):
        k1 = f(t, x, u_stages[0])
        k2 = f(t + h, x + h * k1, u_stages[1])
        return x + (h / 2.0) * (k1 + k2)


@dataclass(frozen=True)
class RK4:
    """Classical fourth-order Runge-Kutta. The two midpoint stages share one control value."""

    name: str = "rk4"
    stage_fractions: tuple[float, ...] = (0.0, 0.5, 1.0)

    def step(self, f: RHS, t: Any, x: Any, u_stages: Sequence[Any], h: Any, xp: ArrayNamespace):
        u0, um, u1 = u_stages
        k1 = f(t, x, u0)
        k2 = f(t + h / 2.0, x + (h / 2.0) * k1, um)
        k3 = f(t + h / 2.0, x + (h / 2.0) * k2, um)
        k4 = f(t + h, x + h * k3, u1)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


SCHEMES: dict[str, FixedStepScheme] = {"euler": ExplicitEuler(), "heun": Heun(), "rk4": RK4()}


def get_scheme(scheme: str | FixedStepScheme) -> FixedStepScheme:
    """Resolve a scheme name ("rk4", "heun", "euler") or pass a scheme object through."""
    if isinstance(scheme, str):
        if scheme not in SCHEMES:
            raise MusclesimError(
                f"unknown integration scheme '{scheme}'; valid: {', '.join(SCHEMES)} "
                f"({closest(scheme, SCHEMES)})"
            )
        return SCHEMES[scheme]
    if not isinstance(scheme, FixedStepScheme):
        raise MusclesimError(
            "scheme must be a name or an object with 'name', 'stage_fractions' and "
            "step(f, t, x, u_stages, h, xp)"
        )
    fr = tuple(scheme.stage_fractions)
    if not fr or any(not (0.0 <= c <= 1.0) for c in fr):
        raise MusclesimError(f"scheme '{scheme.name}': stage_fractions must lie in [0, 1]: {fr}")
    return scheme
