"""Engines that run the step map ``(y, c) -> (y_next, o)`` (:mod:`musclesim.ocp.stepmap`).

Each engine implements only the two loops of any fixed-step map, for any problem,

    forward:  y_{k+1}, o_k = step(y_k, c_k), k = 0 .. R-1 (optionally stopped after the first
              fall of output row ``stop_row`` through zero: nothing after an event is needed);
    reverse:  λ_k = (∂y_{k+1}/∂y_k)ᵀ λ_{k+1} + (∂o_k/∂y_k)ᵀ ō_k,
              c̄_k = (∂y_{k+1}/∂c_k)ᵀ λ_{k+1} + (∂o_k/∂c_k)ᵀ ō_k   for seeds ō_k,

and knows nothing of J, c, events or tasks (:mod:`musclesim.ocp.step_shooting` reads them):

* :class:`LoopEngine` — casadi's ``mapaccum`` of the step in its virtual machine (the step
  JIT-compiled with ``ParameterOptimization(compile=True)``); the reverse loop is casadi's
  reverse mode of the same graph;
* :class:`CompiledEngine` — both loops as C (:class:`musclesim.native.sweeps.StepSweeps`);
* :class:`NumpyEngine` — the forward loop of the numpy step map
  (:class:`musclesim.ocp.numpy_stepmap.NumpyStepMap`) on a batch of columns (numpy backend,
  finite-difference gradients only: no reverse loop).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from musclesim.integrate.events import crossing, first_crossing


class LoopEngine:
    """The step map in casadi's virtual machine (module docstring)."""

    name = "loop"

    def __init__(self, step: Any, rows: int, nadj: int) -> None:
        import casadi as ca

        self.step, self.R, self.nadj = step, rows, nadj
        self.ny, self.nc, self.no = step.nnz_in(0), step.nnz_in(1), step.nnz_out(1)
        acc = step.mapaccum("steps", rows)
        y0 = ca.MX.sym("y0", self.ny)
        C = ca.MX.sym("C", self.nc, rows)
        Y, O = acc(y0, C)
        self._fwd = ca.Function("forward", [y0, C], [Y, O])
        seeds = ca.MX.sym("seeds", self.no * rows, nadj)
        self._rev = ca.Function("reverse", [y0, C, seeds],
                                [ca.jtimes(ca.vec(O), ca.vec(C), seeds, True)])
        self._step_rev = None

    def forward(self, y0: np.ndarray, C: np.ndarray, stop_row: int = -1
                ) -> tuple[np.ndarray, np.ndarray, int]:
        """(Y (R + 1, ny) with Y[0] = y0, O (R, no), rows done); a non-finite state ends the
        rows done (later rows are meaningless)."""
        Y, O = self._fwd(y0, np.asarray(C, float).T)
        Y = np.vstack([np.asarray(y0, float)[None, :], np.asarray(Y, float).T])
        O = np.asarray(O, float).T
        bad = ~(np.isfinite(Y[1:]).all(axis=1) & np.isfinite(O).all(axis=1))
        done = int(np.argmax(bad)) + 1 if bad.any() else self.R
        if stop_row >= 0:
            cr = crossing(O[:done, stop_row])
            if cr is not None:
                done = cr[0] + 1
        return Y, O, done

    def reverse(self, Y: np.ndarray, C: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """C̄ (n, nc, nadj) for seeds (n, no, nadj) on the first n rows' outputs."""
        seeds = np.asarray(seeds, float)
        n = seeds.shape[0]
        if np.isfinite(Y).all():
            full = np.zeros((self.R, self.no, self.nadj))
            full[:n] = seeds
            vec = full.transpose(0, 1, 2).reshape(self.R * self.no, self.nadj)
            out = np.asarray(self._rev(Y[0], np.asarray(C, float).T, vec), float)
            return out.reshape(self.R, self.nc, self.nadj)[:n]
        # states past the seeded rows are not finite (after an event): the reverse of the whole
        # graph would spread 0 * NaN, so only the seeded rows are swept, step by step
        return self._reverse_steps(Y, C, seeds)

    def _reverse_steps(self, Y: np.ndarray, C: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        import casadi as ca

        if self._step_rev is None:
            y, c = ca.SX.sym("y", self.ny), ca.SX.sym("c", self.nc)
            yn, o = self.step(y, c)
            ly, lo = ca.SX.sym("ly", self.ny, self.nadj), ca.SX.sym("lo", self.no, self.nadj)
            out = ca.jtimes(ca.vertcat(yn, o), ca.vertcat(y, c), ca.vertcat(ly, lo), True)
            self._step_rev = ca.Function("step_reverse", [y, c, ly, lo], [out])
        n = seeds.shape[0]
        lam = np.zeros((self.ny, self.nadj))
        Cbar = np.zeros((n, self.nc, self.nadj))
        for k in range(n - 1, -1, -1):
            g = np.asarray(self._step_rev(Y[k], C[k], lam, seeds[k]), float)
            lam, Cbar[k] = g[:self.ny], g[self.ny:]
        return Cbar


class CompiledEngine:
    """The step map's forward and reverse loops in C (module docstring)."""

    name = "compiled"

    def __init__(self, step: Any, nadj: int) -> None:
        from musclesim.native.sweeps import StepSweeps

        self.nadj = nadj
        self.sweeps = StepSweeps(step, nadj=nadj)
        self.ny, self.nc, self.no = self.sweeps.ny, self.sweeps.nc, self.sweeps.no

    def forward(self, y0: np.ndarray, C: np.ndarray, stop_row: int = -1
                ) -> tuple[np.ndarray, np.ndarray, int]:
        """As :meth:`LoopEngine.forward`; rows beyond those done are uninitialised."""
        return self.sweeps.forward(y0, C, stop_row=stop_row)

    def reverse(self, Y: np.ndarray, C: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """As :meth:`LoopEngine.reverse`."""
        Cbar, _ = self.sweeps.reverse(Y, C, seeds)
        return Cbar


class NumpyEngine:
    """The forward loop of the numpy step map over B columns (module docstring).

    Each column runs until it is done: its state is no longer finite, or (``stop_row`` >= 0)
    that output row has fallen through zero (the rule of :mod:`musclesim.integrate.events`); the
    loop ends when every column is done. The terminal rows are not evaluated in the loop: the
    reader asks for them where it reads (``NumpyStepMap.terminal``). A non-finite output row
    does not end a column (a non-finite signal never crosses).
    """

    name = "numpy"

    def __init__(self, step_map: Any) -> None:
        self.map = step_map
        self.ny, self.nc, self.no = step_map.ny, step_map.nc, step_map.no

    def forward(self, y0: np.ndarray, C: np.ndarray, stop_row: int = -1
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str | None]]:
        """(Y (R + 1, ny, B) with Y[0] = y0, O (R, no, B), rows done (B,), each column's first
        exception or None) for step inputs C (R, nc, B); rows beyond a column's done are NaN."""
        R, _, B = C.shape
        Y = np.full((R + 1, self.ny, B), np.nan)
        O = np.full((R, self.no, B), np.nan)
        Y[0] = np.asarray(y0, float)[:, None]
        done = np.full(B, R)
        errors: list[str | None] = [None] * B
        act = np.arange(B)
        for k in range(R):
            cols = slice(None) if act.size == B else act  # no copies while all run
            err: list[str | None] = [None] * act.size
            Yn, Ok = self.map.step(Y[k][:, cols], C[k][:, cols], err, terminal=False)
            Y[k + 1][:, cols], O[k][:, cols] = Yn, Ok
            if any(err):
                for i, e in zip(act, err, strict=True):
                    errors[i] = errors[i] or e
            ended = ~np.isfinite(Yn).all(axis=0)
            if stop_row >= 0 and k >= 1:
                ended |= first_crossing(O[k - 1:k + 1, stop_row][:, cols])[0] == 1
            if ended.any():
                done[act[ended]] = k + 1
                act = act[~ended]
                if act.size == 0:
                    break
        return Y, O, done, errors
