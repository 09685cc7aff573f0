"""Compiled forward and reverse sweeps of a fixed-step map (issue 5, items 2 and 4).

A fixed-step shooting evaluation is a loop ``y_{k+1}, o_k = step(y_k, c_k)``, k = 0 … N−1, over
the grid; its exact gradient is the reverse (adjoint, costate) loop

    λ_k = (∂y_{k+1}/∂y_k)ᵀ λ_{k+1} + (∂o_k/∂y_k)ᵀ ō_k,
    c̄_k = (∂y_{k+1}/∂c_k)ᵀ λ_{k+1} + (∂o_k/∂c_k)ᵀ ō_k

with seeds ō_k on the signals. casadi's ``mapaccum`` and its reverse derivative run these loops in
casadi's virtual machine, one call of the (compiled) step per grid point. Here both loops are C:
casadi generates the step and its reverse-mode derivative (``Function.reverse(nadj)``, which
recomputes the primal of one step and back-propagates ``nadj`` seed columns), and a small
driver written below loops over the grid. The forward sweep can stop at the first grid point
where signal ``crossing_row`` changes sign from positive to non-positive (the lift-off event:
nothing after it is needed).

The library is compiled once per machine and cached
(:func:`musclesim.native.compiled.build_library`);
the step and its reverse derivative of the jump are ~1.3 MB of C and take ~19 s to compile.
Results equal casadi's VM evaluation to round-off (FMA contraction: ~1e-12 relative; tests:
``tests/test_sweeps.py``).
"""

from __future__ import annotations

import ctypes
import logging
from pathlib import Path
from typing import Any

import numpy as np

from .compiled import FAST_FLAGS as _FAST_FLAGS
from .compiled import build_staged, cpu_key

log = logging.getLogger("musclesim.native.sweeps")

FLAGS: tuple[str, ...] = ("-O3", "-march=native", "-ffp-contract=off", "-fPIC", "-shared")
"""The optimised build. Measured on the jump step (4200 steps, forward / reverse with two seeds,
compile time): -O1 14.1 / 50.6 ms, 11 s; -O2 12.6 / 50.2 ms, 18 s; -O3 -march=native 11.8 /
39.6 ms, 19 s (an earlier day); -O3 -march=native 11.2 / 42.9 ms and with -ffp-contract=off
11.5 / 44.5 ms, 18 s; -O0 31.8 / 177 ms, 1.7 s (same run, AVX-512 EPYC). Without
-ffp-contract=off gcc fuses a*b + c into FMA instructions where the CPU has them: states then
differ from the -O0 build (and between machines) by 2e-7, adjoints by 3e-2; with it the two
builds are bit-identical (tests/test_sweeps_builds.py), so swapping one for the other mid-solve
changes nothing."""

FAST_FLAGS = _FAST_FLAGS
"""The first build on a machine: 1.7 s to compile, then used until the optimised build, compiled
in the background, is ready (:class:`StepSweeps`; :func:`.compiled.build_staged`)."""


_DRIVER = r"""
#include <string.h>
#include <math.h>

#define NY {ny}
#define NC {nc}
#define NO {no}
#define NADJ {nadj}

/* y_{{k+1}}, o_k = step(y_k, c_k) for k = 0..n-1; Y: (n+1) x NY, C: n x NC, O: n x NO (row-major).
   stop >= 0: return after the first k >= 1 with O[k-1][stop] > 0 and O[k][stop] <= 0.
   Also returns early (after step k) when y_{{k+1}} or o_k is not finite. Returns steps done. */
CASADI_SYMBOL_EXPORT int ms_forward(int n, const double* y0, const double* C, double* Y,
                                    double* O, int stop) {{
  const casadi_real* arg[{sz_arg_f}];
  casadi_real* res[{sz_res_f}];
  casadi_int iw[{sz_iw_f} + 1];
  casadi_real w[{sz_w_f} + 1];
  memcpy(Y, y0, NY * sizeof(double));
  for (int k = 0; k < n; ++k) {{
    arg[0] = Y + (size_t)k * NY;
    arg[1] = C + (size_t)k * NC;
    res[0] = Y + (size_t)(k + 1) * NY;
    res[1] = O + (size_t)k * NO;
    {step}(arg, res, iw, w, 0);
    int ok = 1;
    for (int i = 0; i < NY; ++i) ok &= isfinite(res[0][i]) ? 1 : 0;
    for (int i = 0; i < NO; ++i) ok &= isfinite(res[1][i]) ? 1 : 0;
    if (!ok) return k + 1;
    if (stop >= 0 && k > 0 && O[(size_t)(k - 1) * NO + stop] > 0 && res[1][stop] <= 0)
      return k + 1;
  }}
  return n;
}}

/* Reverse sweep over steps k = n-1..0. lam: NY x NADJ (column-major), in: adjoint of y_n,
   out: adjoint of y_0. AO: n x (NO*NADJ) seeds on the signals; AC: n x (NC*NADJ) output. */
CASADI_SYMBOL_EXPORT int ms_reverse(int n, const double* Y, const double* C, const double* AO,
                                    double* AC, double* lam) {{
  const casadi_real* arg[{sz_arg_r}];
  casadi_real* res[{sz_res_r}];
  casadi_int iw[{sz_iw_r} + 1];
  casadi_real w[{sz_w_r} + 1];
  double lam_new[NY * NADJ];
  for (int i = 0; i < {sz_arg_r}; ++i) arg[i] = 0;
  for (int k = n - 1; k >= 0; --k) {{
    arg[0] = Y + (size_t)k * NY;
    arg[1] = C + (size_t)k * NC;
    arg[2] = 0;
    arg[3] = 0;
    arg[4] = lam;
    arg[5] = AO + (size_t)k * NO * NADJ;
    res[0] = lam_new;
    res[1] = AC + (size_t)k * NC * NADJ;
    {rev}(arg, res, iw, w, 0);
    memcpy(lam, lam_new, sizeof(lam_new));
  }}
  return 0;
}}
"""


class StepSweeps:
    """Compiled forward and reverse loops of ``step(y, c) -> (y_next, o)`` (both dense vectors).

    Parameters
    ----------
    step : casadi SX Function with inputs y (ny), c (nc) and outputs y_next (ny), o (no)
    nadj : number of adjoint seed columns propagated together by :meth:`reverse`

    Raises RuntimeError when the library cannot be built (no compiler, compilation disabled).
    """

    def __init__(self, step: Any, *, nadj: int, flags: tuple[str, ...] = FLAGS) -> None:
        import casadi as ca

        if step.n_in() != 2 or step.n_out() != 2:
            raise ValueError(f"{step.name()}: need inputs (y, c) and outputs (y_next, o)")
        self.ny, self.nc = step.nnz_in(0), step.nnz_in(1)
        self.no = step.nnz_out(1)
        if step.nnz_out(0) != self.ny:
            raise ValueError(f"{step.name()}: y_next has {step.nnz_out(0)} entries, y {self.ny}")
        self.nadj = nadj
        rev = step.reverse(nadj)
        names = [step.name(), rev.name()]
        cg = ca.CodeGenerator("sweeps.c", {"with_header": False})
        cg.add(step)
        cg.add(rev)
        src = cg.dump() + _DRIVER.format(
            ny=self.ny, nc=self.nc, no=self.no, nadj=nadj, step=names[0], rev=names[1],
            sz_arg_f=step.sz_arg(), sz_res_f=step.sz_res(), sz_iw_f=step.sz_iw(),
            sz_w_f=step.sz_w(), sz_arg_r=rev.sz_arg(), sz_res_r=rev.sz_res(),
            sz_iw_r=rev.sz_iw(), sz_w_r=rev.sz_w())
        name, key = f"sweeps_{names[0]}", ca.__version__ + cpu_key()
        #: path of the optimised library while it is being built in the background
        self.upgrade: Path | None
        lib_path, self.upgrade = build_staged(src, name, flags=flags, key_extra=key)
        self._load(lib_path)

    def _load(self, lib_path: Path) -> None:
        lib = ctypes.CDLL(str(lib_path))
        dp = ctypes.POINTER(ctypes.c_double)
        lib.ms_forward.argtypes = [ctypes.c_int, dp, dp, dp, dp, ctypes.c_int]
        lib.ms_forward.restype = ctypes.c_int
        lib.ms_reverse.argtypes = [ctypes.c_int, dp, dp, dp, dp, dp]
        lib.ms_reverse.restype = ctypes.c_int
        self._lib, self.library = lib, lib_path

    def _swap_when_ready(self) -> None:
        """Load the optimised build once the background compile has put it in place (a stat
        per sweep); both builds compute bit-identical results (see :data:`FLAGS`)."""
        if self.upgrade is not None and self.upgrade.exists():
            self._load(self.upgrade)
            log.info("swapped in the optimised build %s", self.upgrade.name)
            self.upgrade = None

    @staticmethod
    def _ptr(a: np.ndarray):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def forward(self, y0: np.ndarray, C: np.ndarray, *, stop_row: int = -1
                ) -> tuple[np.ndarray, np.ndarray, int]:
        """(Y (n+1, ny), O (n, no), steps done) for controls C (n, nc) from y0.

        ``stop_row`` ≥ 0 stops after the first grid point k ≥ 1 where o[stop_row] goes from
        > 0 to ≤ 0; a non-finite state or signal also stops the loop (after that step). Rows
        beyond the steps done are left uninitialised (np.empty).
        """
        self._swap_when_ready()
        C = np.ascontiguousarray(C, float)
        n = C.shape[0]
        if C.shape != (n, self.nc):
            raise ValueError(f"controls have shape {C.shape}, expected (n, {self.nc})")
        y0 = np.ascontiguousarray(y0, float).reshape(self.ny)
        Y = np.empty((n + 1, self.ny))
        O = np.empty((n, self.no))
        done = self._lib.ms_forward(n, self._ptr(y0), self._ptr(C), self._ptr(Y), self._ptr(O),
                                    int(stop_row))
        return Y, O, int(done)

    def reverse(self, Y: np.ndarray, C: np.ndarray, seeds: np.ndarray,
                lam: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Adjoints over the first n = len(seeds) steps: (C̄ (n, nc, nadj), λ_0 (ny, nadj)).

        ``seeds``: (n, no, nadj) adjoint seeds on the signals o_k; ``lam``: adjoint of y_n
        (ny, nadj), zero by default. Y and C are the forward sweep's arrays (at least n rows).
        """
        self._swap_when_ready()
        seeds = np.asarray(seeds, float)
        n = seeds.shape[0]
        if seeds.shape != (n, self.no, self.nadj):
            raise ValueError(f"seeds have shape {seeds.shape}, expected (n, {self.no}, "
                             f"{self.nadj})")
        if Y.shape[0] < n or C.shape[0] < n:
            raise ValueError(f"{n} seeded steps but only {C.shape[0]} forward steps")
        AO = np.ascontiguousarray(seeds.transpose(0, 2, 1)).reshape(n, -1)  # column-major
        AC = np.zeros((n, self.nadj * self.nc))
        lam_ = np.zeros((self.nadj, self.ny)) if lam is None else \
            np.ascontiguousarray(np.asarray(lam, float).T)
        Yc = np.ascontiguousarray(Y[:n], float)
        Cc = np.ascontiguousarray(C[:n], float)
        self._lib.ms_reverse(n, self._ptr(Yc), self._ptr(Cc), self._ptr(AO), self._ptr(AC),
                             self._ptr(lam_))
        return AC.reshape(n, self.nadj, self.nc).transpose(0, 2, 1), lam_.T.copy()
