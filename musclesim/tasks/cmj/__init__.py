"""The maximum-height countermovement jump (paper Eqs. 33–35) as a task.

* :mod:`.problem` — the problem (model, standing state, lift-off EventTime, Eq. 33, joint ranges
  and friction) and the method it is solved with; guesses;
* :mod:`.strategy` — the staged solve, multi-start, the bang-bang comparator, the Radau check;
* :mod:`.summary`, :mod:`.plots`, :mod:`.report` — the jump's numbers, Figs. 5–8 and the output
  folder; :mod:`.run` — the command line (``examples/cmj.py``, ``musclesim cmj``).
"""

from . import report
from .problem import (
    CMJ,
    DEFAULT_STEPS,
    PATH_EPSILON,
    PATH_SCALE,
    VIOLATION_TOL,
    build_paper_problem,
    build_problem,
    countermovement_guess,
    countermovement_profile,
    liftoff_guess,
    method,
    rosenbrock_scheme,
)
from .strategy import (
    UNIAXIAL_EXTENSORS,
    CMJResult,
    checked,
    feasible,
    penalty,
    solve_bang_bang_event,
    solve_cmj,
    solve_cmj_paper,
    solve_staged,
    verify_with_radau,
)

__all__ = [
    "CMJ",
    "CMJResult",
    "DEFAULT_STEPS",
    "PATH_EPSILON",
    "PATH_SCALE",
    "UNIAXIAL_EXTENSORS",
    "VIOLATION_TOL",
    "build_paper_problem",
    "build_problem",
    "checked",
    "countermovement_guess",
    "countermovement_profile",
    "feasible",
    "liftoff_guess",
    "method",
    "penalty",
    "report",
    "rosenbrock_scheme",
    "solve_bang_bang_event",
    "solve_cmj",
    "solve_cmj_paper",
    "solve_staged",
    "verify_with_radau",
]
