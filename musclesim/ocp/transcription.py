"""One interface for every way of turning a :class:`~musclesim.ocp.problem.Problem` into an NLP.

A transcription chooses the decision vector w and writes the problem's performance index
(Eq. 6) and constraints (Eqs. 2-5, 19-20) as functions of it:

* single shooting, the paper's parameter optimisation (Eqs. 16-28, Fig. 1): w = z, the nodal
  controls and t_f (Eq. 24); the dynamics are integrated forward
  (:class:`musclesim.ocp.single_shooting.SingleShooting`);
* multiple shooting of the same parameterisation: w = [z, segment start states], continuity
  between segments as equalities (:class:`musclesim.ocp.multiple_shooting.SegmentedShooting`);
* direct collocation: w = states at the mesh and collocation points, controls and t_f; the
  dynamics as defects (:class:`musclesim.ocp.collocation.RadauCollocation`).

Each implements :class:`Transcription`; :func:`transcribe` picks the one for a method object
(:class:`~musclesim.ocp.method.ParameterOptimization`,
:class:`~musclesim.ocp.multiple_shooting.MultipleShooting`,
:class:`~musclesim.ocp.collocation.DirectCollocation`) and
:func:`musclesim.ocp.solve.solve` is ``transcribe(problem, method)`` followed by
``solve(guess(start))``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.problem import Problem
from musclesim.ocp.solution import Solution
from musclesim.trajectory import Trajectory


class Transcription(ABC):
    """A problem transcribed to an NLP in w: min J(w) subject to the constraint vector c(w)
    (its groups named by :meth:`constraint_kinds`: ``"eq"`` rows = 0, ``"ineq"`` rows <= 0)
    and the bounds lb <= w <= ub. All in physical units; scaling is the solver's business."""

    #: a short name for reports ("single shooting", "multiple shooting", "radau collocation")
    name: str = ""
    problem: Problem
    method: Any

    @staticmethod
    @abstractmethod
    def supports(problem: Problem, method: Any) -> str | None:
        """None if this transcription can take ``problem`` with ``method``, else the reason."""

    @property
    @abstractmethod
    def nw(self) -> int:
        """Length of w."""

    @abstractmethod
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) of w."""

    @abstractmethod
    def guess(self, start: Trajectory | Solution | np.ndarray | None = None) -> np.ndarray:
        """w from a start: None (the transcription's generic guess), a w vector, a Trajectory
        or a Solution (of any transcription: states and controls resampled)."""

    @abstractmethod
    def evaluate(self, w: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
        """J(w) and the constraint values by group."""

    @abstractmethod
    def constraint_kinds(self) -> dict[str, str]:
        """Group name -> "eq" or "ineq", in the order of :meth:`evaluate`'s groups."""

    @abstractmethod
    def derivatives(self, w: np.ndarray) -> tuple[np.ndarray, Any]:
        """(dJ/dw (nw,), dc/dw (nc, nw): dense or scipy sparse), c in group order."""

    @abstractmethod
    def trajectory(self, w: np.ndarray) -> Trajectory:
        """States and controls of w over [0, t_f]."""

    @abstractmethod
    def solve(self, w0: np.ndarray, *, warm: bool = False) -> Solution:
        """Optimise from w0; ``warm``: w0 comes from a solution (an interior-point solver
        then starts with a small barrier parameter)."""

    # --- shared ---------------------------------------------------------------------------
    def max_violation(self, w: np.ndarray) -> float:
        """Largest constraint violation at w (raw units)."""
        _, groups = self.evaluate(w)
        kinds = self.constraint_kinds()
        worst = 0.0
        for name, v in groups.items():
            if v.size:
                v = np.abs(v) if kinds[name] == "eq" else np.maximum(v, 0.0)
                worst = max(worst, float(np.max(v)))
        return worst


def transcribe(problem: Problem, method: Any = None) -> Transcription:
    """The transcription of ``problem`` that ``method`` asks for (module docstring); a clear
    error if the method is not one, or cannot take this problem."""
    from musclesim.ocp.collocation import DirectCollocation, RadauCollocation
    from musclesim.ocp.method import ParameterOptimization
    from musclesim.ocp.multiple_shooting import MultipleShooting, SegmentedShooting
    from musclesim.ocp.single_shooting import SingleShooting

    method = method if method is not None else ParameterOptimization()
    kinds = ((ParameterOptimization, SingleShooting), (MultipleShooting, SegmentedShooting),
             (DirectCollocation, RadauCollocation))
    for cls, impl in kinds:
        if isinstance(method, cls):
            reason = impl.supports(problem, method)
            if reason is not None:
                raise MusclesimError(f"Problem '{problem.name}': {impl.name} cannot take it: "
                                     f"{reason}")
            return impl(problem, method)
    raise MusclesimError(f"method must be a ParameterOptimization, MultipleShooting or "
                         f"DirectCollocation, got {type(method).__name__}")
