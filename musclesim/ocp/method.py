"""Settings of the parameter optimisation method (Fig. 1), as a frozen, validated dataclass."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

from musclesim.errors import MusclesimError, closest
from musclesim.integrate.schemes import FixedStepScheme, get_scheme
from musclesim.ocp.differentiation import ForwardDifferences, Gradient, as_gradient

PARAMETERIZATIONS = ("linear", "constant", "switching", "pulse")
NLPS = ("slsqp", "trust-constr", "ipopt")
PATH_MODES = ("integral", "summed", "nodes")
ENGINES = ("loop", "compiled")


def _choice(name: str, value: str, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise MusclesimError(
            f"ParameterOptimization: {name}='{value}' is not valid; valid: {', '.join(valid)} "
            f"({closest(str(value), valid)})"
        )


@dataclass(frozen=True, kw_only=True)
class ParameterOptimization:
    """How to turn the optimal control problem into a parameter optimisation and solve it.

    Parameters (all keyword-only):
        nodes: nodal points per control, w (Eq. 23); ignored for ``"switching"``.
        parameterization: "linear" (Eq. 23), "constant" (piecewise constant), "switching"
            (bang-bang, parameters = switching times in a fixed order) or "pulse" (bang-bang,
            one independent window per control); see :mod:`musclesim.ocp.controls`.
        switches: switching times per control (``"switching"`` only).
        first_level: "upper" or "lower", or a mapping control name -> level: the bound each
            bang-bang control starts at.
        steps: fixed integration steps over [0, t_f] (Eq. 22). ``None``: the smallest multiple of
            the number of control intervals that is >= 200, so that kinks of the control fall on
            step boundaries. For ``"switching"`` each arc gets ``ceil(steps / arcs)`` steps.
        scheme: "rk4" (default), "heun", "euler" or any
            :class:`~musclesim.integrate.schemes.FixedStepScheme`.
        gradient: a :mod:`musclesim.ocp.differentiation` object: ``ForwardDifferences()``
            (default, Fig. 1 step 4; ``lanes=8`` on SIMD lanes with the compiled engine),
            ``CentralDifferences()`` or ``Adjoint()`` (casadi backend: reverse sweeps of the
            step map); the names "forward", "central" and "exact" are accepted.
        fd_step: relative finite-difference step in scaled variables for a gradient given by
            name; ``None`` chooses sqrt(eps) (forward) or eps**(1/3) (central), see
            :mod:`musclesim.ocp.gradients`.
        engine: casadi backend: "loop" (default: the step map run by casadi's virtual machine,
            JIT-compiled with ``compile``) or "compiled" (forward and reverse sweeps of the step
            map as C loops, :mod:`musclesim.native.sweeps`; needs a C compiler).
        nlp: "slsqp" (scipy, default; Fig. 1 step 5), "trust-constr" (scipy) or "ipopt"
            (casadi nlpsol; casadi backend only).
        path_constraints: "integral" (Eqs. 12-15, ``int min^2(-S, 0) dt <= path_epsilon`` per
            row), "summed" (one integral of the sum over all rows <= path_epsilon: one
            constraint and one adjoint however many rows) or "nodes"
            (``S <= 0`` at ``path_points`` grid points).
        path_epsilon: tolerance of the integral path constraints, in [S]^2 s. The exact
            ``<= 0`` of Eq. 15 is degenerate (the constraint and its gradient vanish wherever it
            holds), so SQP needs a small positive bound; 1e-6 allows an RMS violation of
            sqrt(1e-6 / t_f), i.e. 1e-3 [S] over one second.
        path_points: grid points at which path constraints are sampled ("nodes" mode and the
            step safeguard); ``None``: every grid point, but at most 200 (evenly sub-sampled).
            In "nodes" mode every sample is a constraint row: with gradient="exact" the
            Jacobian costs about min(nz, nc) forward sweeps, so keep it to tens of points on
            large problems (or use "integral", whose few rows are differentiated in reverse).
        safeguard_margin: step-size safeguard (Fig. 1 step 6). ``None``: only trial points whose
            integration fails are rejected; a number: trial points whose sampled path
            constraints exceed max(0, value at the current iterate) + margin are rejected too.
        scaling: scale variables and constraints (see :mod:`musclesim.ocp.scaling`).
        max_iter, tol: NLP iteration limit and tolerance (on the scaled problem).
        executor: a ``concurrent.futures.Executor`` (process pool, dask Client executor) for the
            perturbed integrations; ``None`` evaluates in-process (batched when possible).
        checkpoint: path of a JSON checkpoint written (atomically) every iteration.
        resume: continue from ``checkpoint`` (replaying cached evaluations).
        verbose: print one line per iteration (always logged to ``musclesim.ocp``).
        callback: called after every iteration with an :class:`~musclesim.ocp.nlp.IterationInfo`.
        ipopt_options: extra options for IPOPT (``nlp="ipopt"``).
        compile: casadi backend only: compile the one-step Function (and its derivatives) to
            machine code with casadi's JIT (the system C compiler, ``-O1``). About 10x faster
            evaluations and gradients on the muscle model; costs a few seconds of compilation
            per build and needs a C compiler (gcc) at run time.
    """

    nodes: int = 21
    parameterization: str = "linear"
    switches: int = 1
    first_level: str | Mapping[str, str] = "upper"
    steps: int | None = None
    scheme: str | FixedStepScheme = "rk4"
    gradient: str | Gradient = "forward"
    fd_step: float | None = None
    engine: str = "loop"
    nlp: str = "slsqp"
    path_constraints: str = "integral"
    path_epsilon: float = 1e-6
    path_points: int | None = None
    safeguard_margin: float | None = None
    scaling: bool = True
    max_iter: int = 200
    tol: float = 1e-8
    executor: Executor | None = None
    checkpoint: str | os.PathLike[str] | None = None
    resume: bool = False
    verbose: bool = True
    callback: Callable[[Any], None] | None = None
    ipopt_options: Mapping[str, Any] | None = None
    compile: bool = False

    def __post_init__(self) -> None:
        _choice("parameterization", self.parameterization, PARAMETERIZATIONS)
        if self.fd_step is not None and not isinstance(self.gradient, str):
            raise MusclesimError(
                f"ParameterOptimization: fd_step={self.fd_step} is for a gradient given by name; "
                f"with a gradient object give the step there, e.g. "
                f"ForwardDifferences(step={self.fd_step})")
        object.__setattr__(self, "gradient", as_gradient(self.gradient, self.fd_step))
        object.__setattr__(self, "fd_step", None)  # now held by the gradient object
        _choice("engine", self.engine, ENGINES)
        g = self.gradient
        if isinstance(g, ForwardDifferences) and g.lanes is not None and self.engine != "compiled":
            raise MusclesimError("ParameterOptimization: ForwardDifferences(lanes=...) runs on "
                                 "the compiled engine; add engine='compiled' or drop lanes")
        _choice("nlp", self.nlp, NLPS)
        _choice("path_constraints", self.path_constraints, PATH_MODES)
        get_scheme(self.scheme)
        need = 2 if self.parameterization == "linear" else 1
        if not isinstance(self.nodes, int) or self.nodes < need:
            raise MusclesimError(
                f"ParameterOptimization: nodes must be an integer >= {need} for "
                f"'{self.parameterization}' controls, got {self.nodes!r}"
            )
        if not isinstance(self.switches, int) or self.switches < 1:
            raise MusclesimError(f"ParameterOptimization: switches must be >= 1: {self.switches}")
        levels = (
            self.first_level.values() if isinstance(self.first_level, Mapping)
            else [self.first_level]
        )
        for lv in levels:
            _choice("first_level", lv, ("upper", "lower"))
        if self.steps is not None and (not isinstance(self.steps, int) or self.steps < 1):
            raise MusclesimError(f"ParameterOptimization: steps must be >= 1: {self.steps!r}")
        if self.fd_step is not None and not (0.0 < float(self.fd_step) < 1.0):
            raise MusclesimError(
                f"ParameterOptimization: fd_step must be in (0, 1): {self.fd_step}"
            )
        if not float(self.path_epsilon) > 0.0:
            raise MusclesimError(
                f"ParameterOptimization: path_epsilon must be > 0 (Eq. 15 with '<= 0' is "
                f"degenerate for SQP), got {self.path_epsilon}"
            )
        if self.path_points is not None and self.path_points < 1:
            raise MusclesimError("ParameterOptimization: path_points must be >= 1")
        if self.safeguard_margin is not None and not float(self.safeguard_margin) >= 0.0:
            raise MusclesimError("ParameterOptimization: safeguard_margin must be >= 0 or None")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise MusclesimError(f"ParameterOptimization: max_iter must be >= 1: {self.max_iter}")
        if not float(self.tol) > 0.0:
            raise MusclesimError(f"ParameterOptimization: tol must be > 0: {self.tol}")
        if self.executor is not None and not hasattr(self.executor, "submit"):
            raise MusclesimError("ParameterOptimization: executor must have submit() "
                                 "(a concurrent.futures.Executor)")
        if self.resume and self.checkpoint is None:
            raise MusclesimError("ParameterOptimization: resume=True needs checkpoint=<path>")
        if self.callback is not None and not callable(self.callback):
            raise MusclesimError("ParameterOptimization: callback must be callable")

    def settings(self) -> dict[str, Any]:
        """The settings that determine the result (stored in checkpoints)."""
        scheme = get_scheme(self.scheme)
        return {
            "nodes": self.nodes,
            "parameterization": self.parameterization,
            "switches": self.switches,
            "first_level": dict(self.first_level) if isinstance(self.first_level, Mapping)
            else self.first_level,
            "steps": self.steps,
            "scheme": scheme.name,
            "gradient": repr(self.gradient),
            "engine": self.engine,
            "fd_step": self.fd_step,
            "nlp": self.nlp,
            "path_constraints": self.path_constraints,
            "path_epsilon": self.path_epsilon,
            "path_points": self.path_points,
            "safeguard_margin": self.safeguard_margin,
            "scaling": self.scaling,
            "max_iter": self.max_iter,
            "tol": self.tol,
        }
