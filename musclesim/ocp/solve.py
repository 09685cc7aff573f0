"""The front door, ``solve(problem, method, z0=None)`` (Fig. 1, steps 1-7, for the paper's
parameter optimisation; the same call for multiple shooting and direct collocation)."""

from __future__ import annotations

import numpy as np

from musclesim.errors import MusclesimError
from musclesim.ocp.evaluation import Evaluator
from musclesim.ocp.gradients import BatchRunner
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.problem import Problem
from musclesim.ocp.scaling import Scaling
from musclesim.ocp.single_shooting import SingleShooting
from musclesim.ocp.solution import Solution
from musclesim.ocp.transcription import transcribe


def solve(problem: Problem, method=None, z0=None) -> Solution:
    """Solve ``problem`` and return a :class:`Solution`: ``transcribe(problem, method)``
    (:func:`musclesim.ocp.transcription.transcribe`), then its ``solve`` from ``z0``.

    ``method``: a :class:`ParameterOptimization` (the default: the paper's single shooting),
    a :class:`~musclesim.ocp.multiple_shooting.MultipleShooting` or a
    :class:`~musclesim.ocp.collocation.DirectCollocation`. ``z0``: the start, as the
    transcription's ``guess`` takes it — None (its generic guess), its decision vector
    (parameter optimisation: z = [a_1 ... a_m, t_f], Eq. 24, physical units, clipped into the
    bounds), or a Trajectory or Solution (multiple shooting and collocation; a Solution
    warm-starts an interior-point solver).
    """
    tr = transcribe(problem, method)
    return tr.solve(tr.guess(z0), warm=isinstance(z0, Solution))


def evaluate_gradient(
    problem: Problem, method: ParameterOptimization | None = None, z: np.ndarray | None = None
) -> dict[str, np.ndarray | float | bool]:
    """J, c and their derivatives with respect to z (physical units) at one point.

    Uses the method's gradient setting (forward/central/exact) and executor, exactly as
    :func:`solve` does in Fig. 1 step 4. Returns a dict with ``J``, ``c``, ``dJ`` (nz,),
    ``dc`` (nc, nz), ``ok`` and ``integrations`` (forward integrations used).
    """
    method = method if method is not None else ParameterOptimization(verbose=False)
    ss = SingleShooting(problem, method)
    tr, shooting = ss.layout, ss.shooting
    z = tr.guess.copy() if z is None else np.asarray(z, float).reshape(-1)
    D = Scaling.variables(tr.lb, tr.ub, z, method.scaling)
    ev = Evaluator(tr, shooting, BatchRunner(shooting, method.executor), D)
    rec = ev.point(z / D)
    gJ, Jc = ev.gradient(z / D)
    return {"J": rec.J, "c": rec.c, "dJ": gJ / D, "dc": Jc / D[None, :], "ok": rec.ok,
            "integrations": ev.integrations}


def evaluate(problem: Problem, method: ParameterOptimization, Z: np.ndarray
             ) -> dict[str, np.ndarray | list]:
    """J, c and success of every row of Z (physical units; one shooting map built for all),
    e.g. to rank candidate initial guesses. Returns ``J`` (B,), ``c`` (B, nc), ``ok`` (B,),
    ``errors`` (B,)."""
    ss = SingleShooting(problem, method)
    tr, shooting = ss.layout, ss.shooting
    Z = np.atleast_2d(np.asarray(Z, float))
    if Z.shape[1] != tr.nz:
        raise MusclesimError(f"evaluate: rows of Z have {Z.shape[1]} entries; this problem has "
                             f"{tr.nz} parameters")
    ev = shooting.evaluate(Z)
    return {"J": ev.J, "c": ev.c, "ok": ev.ok, "errors": ev.errors}


def solution_at(problem: Problem, method: ParameterOptimization, z: np.ndarray, *,
                message: str = "evaluated at the given z (not optimised)") -> Solution:
    """The :class:`Solution` (J, constraints, trajectory, controls) at a given z, without
    optimising (a point found elsewhere: another process, a file)."""
    return SingleShooting(problem, method).solution_at(z, message=message)
