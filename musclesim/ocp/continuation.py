"""What a staged or multi-start solve needs, for any task: nodal controls carried from one
horizon to another, which of two solutions to keep, and starts run in turn or over an
executor.

* :func:`resample_nodes`: nodal values (Eq. 24's layout, muscle after muscle, then T) moved
  onto another node count and horizon (continuation: a stage starts from the last one's
  controls spread over a new horizon);
* :func:`violation`, :func:`feasible`, :func:`better`: a feasible solution is kept over an
  infeasible one, however much better its objective; of two feasible ones the lower J; of two
  infeasible ones the less violated;
* :func:`map_starts`: one function over many starts, in this process or through a
  ``concurrent.futures`` executor (its arguments and result must then pickle).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np


def resample_nodes(z: np.ndarray, nu: int, nodes_from: int, T_from: float, T_to: float,
                   nodes_to: int) -> np.ndarray:
    """The nodal values of z = [u nodes of control 1, ..., of control nu, T] on [0, T_from],
    sampled linearly at ``nodes_to`` evenly spaced nodes on [0, T_to]; returns [..., T_to]."""
    z = np.asarray(z, float)
    if z.size != nu * nodes_from + 1:
        raise ValueError(f"resample_nodes: z has {z.size} entries, expected nu * nodes + 1 = "
                         f"{nu * nodes_from + 1}")
    A = z[:-1].reshape(nu, nodes_from)
    t_from = np.linspace(0.0, T_from, nodes_from)
    t_to = np.linspace(0.0, T_to, nodes_to)
    B = np.array([np.interp(t_to, t_from, a) for a in A])
    return np.concatenate([B.ravel(), [T_to]])


def violation(sol) -> float:
    """How far a solution is outside its constraints: the largest path-constraint row (the
    integral form of Eqs. 12–15: integral less ε) and the largest violation of every row
    (``sol.max_violation``)."""
    path = np.asarray(getattr(sol, "constraints", {}).get("path", []), float)
    worst_path = float(path.max()) if path.size else -np.inf
    return max(worst_path, float(getattr(sol, "max_violation", 0.0)))


def feasible(sol, tol: float) -> bool:
    """Finite objective and :func:`violation` at most ``tol``."""
    return bool(np.isfinite(sol.J)) and violation(sol) <= tol


def better(a, b, tol: float) -> bool:
    """Whether solution ``a`` is to be kept over ``b`` (module docstring; J is minimised)."""
    fa, fb = feasible(a, tol), feasible(b, tol)
    if fa != fb:
        return fa
    if fa:
        return bool(a.J < b.J - 1e-9)
    return bool(np.isfinite(a.J) and (not np.isfinite(b.J) or violation(a) < violation(b)))


def map_starts(run: Callable[..., Any], starts: Iterable[Sequence[Any]],
               executor: Executor | None = None) -> list[Any]:
    """``run(*args)`` for every ``args`` of ``starts``, in order: in this process, or all
    submitted to ``executor`` first and collected in order."""
    if executor is None:
        return [run(*args) for args in starts]
    futures = [executor.submit(run, *args) for args in starts]
    return [f.result() for f in futures]
