"""Parameter-optimisation optimal control (Pandy, Anderson & Hull 1992, Eqs. 1-28, Fig. 1).

>>> from musclesim.ocp import Problem, FreeFinalTime, ParameterOptimization, solve
>>> sol = solve(problem, ParameterOptimization(nodes=21))           # doctest: +SKIP
"""

from musclesim.integrate.schemes import RK4, ArrayNamespace, ExplicitEuler, FixedStepScheme, Heun
from musclesim.ocp.collocation import DirectCollocation
from musclesim.ocp.controls import NodalControls, PulseControls, SwitchingControls
from musclesim.ocp.differentiation import Adjoint, CentralDifferences, ForwardDifferences
from musclesim.ocp.method import ParameterOptimization
from musclesim.ocp.multiple_shooting import MultipleShooting
from musclesim.ocp.nlp import IterationInfo
from musclesim.ocp.problem import EventTime, FreeFinalTime, Problem
from musclesim.ocp.solution import Solution, Trajectory
from musclesim.ocp.solve import evaluate, evaluate_gradient, solution_at, solve
from musclesim.ocp.transcription import Transcription, transcribe

__all__ = [
    "Adjoint",
    "ArrayNamespace",
    "CentralDifferences",
    "DirectCollocation",
    "EventTime",
    "ExplicitEuler",
    "FixedStepScheme",
    "ForwardDifferences",
    "FreeFinalTime",
    "Heun",
    "IterationInfo",
    "MultipleShooting",
    "NodalControls",
    "ParameterOptimization",
    "Problem",
    "PulseControls",
    "RK4",
    "Solution",
    "SwitchingControls",
    "Trajectory",
    "Transcription",
    "evaluate",
    "evaluate_gradient",
    "solution_at",
    "solve",
    "transcribe",
]
