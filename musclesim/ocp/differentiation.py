"""How the derivatives of J and c with respect to z are computed (Fig. 1, step 4): small frozen
objects, passed as ``ParameterOptimization(gradient=...)``.

* :class:`ForwardDifferences` — the paper's forward differences, one perturbed integration per
  parameter (:mod:`musclesim.ocp.gradients` for the step rule). ``lanes=L`` integrates the
  perturbations together, L per call of a SIMD lane kernel of the step map with prefix sharing
  and per-lane event stopping (:mod:`musclesim.native.lane_fd`; compiled engine only);
  ``lanes=None`` evaluates them as one batch of the engine (or over the method's executor).
* :class:`CentralDifferences` — O(h^2) differences, two integrations per parameter.
* :class:`Adjoint` — exact gradients by one reverse (adjoint) sweep of the step map, seeded at
  the grid points J and c are read from (casadi backend).

The strings "forward", "central" and "exact" name the same objects.
"""

from __future__ import annotations

from dataclasses import dataclass

from musclesim.errors import MusclesimError, closest


@dataclass(frozen=True)
class ForwardDifferences:
    """Forward differences (Fig. 1 step 4); ``step``: relative step (default sqrt(eps));
    ``lanes``: perturbations integrated together on SIMD lanes (compiled engine), or None."""

    step: float | None = None
    lanes: int | None = None
    name: str = "forward"

    def __post_init__(self) -> None:
        _check_step(self.step)
        if self.lanes is not None and (not isinstance(self.lanes, int) or self.lanes < 1):
            raise MusclesimError(f"ForwardDifferences: lanes must be a positive integer or "
                                 f"None, got {self.lanes!r}")


@dataclass(frozen=True)
class CentralDifferences:
    """Central differences; ``step``: relative step (default eps**(1/3))."""

    step: float | None = None
    name: str = "central"

    def __post_init__(self) -> None:
        _check_step(self.step)


@dataclass(frozen=True)
class Adjoint:
    """Exact gradients by reverse (adjoint) sweeps of the step map (casadi backend)."""

    name: str = "exact"


Gradient = ForwardDifferences | CentralDifferences | Adjoint
NAMES = {"forward": ForwardDifferences, "central": CentralDifferences, "exact": Adjoint}


def _check_step(step: float | None) -> None:
    if step is not None and not (0.0 < float(step) < 1.0):
        raise MusclesimError(f"finite-difference step must be in (0, 1): {step}")


def as_gradient(value: object, fd_step: float | None = None) -> Gradient:
    """The gradient object for ``value`` (an object, or one of the names in :data:`NAMES`)."""
    if isinstance(value, (ForwardDifferences, CentralDifferences, Adjoint)):
        return value
    if isinstance(value, str) and value in NAMES:
        cls = NAMES[value]
        return cls() if cls is Adjoint else cls(step=fd_step)
    raise MusclesimError(
        f"ParameterOptimization: gradient={value!r} is not valid; give Adjoint(), "
        f"ForwardDifferences(lanes=...) or CentralDifferences(), or one of "
        f"{', '.join(NAMES)} ({closest(str(value), tuple(NAMES))})"
    )
