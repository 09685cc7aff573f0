"""Batched forward differences of an event-stopped fixed-step map on SIMD lanes (issue 5, item 3).

A forward-difference gradient of the jump needs one perturbed integration per variable (169 + 1
base). They are independent copies of the same loop ``y_{k+1}, o_k = step(y_k, c_k)`` with
different controls, so they are integrated *together*: L of them (one AVX-512 register of
doubles) advance one step per call of a lane kernel
(:func:`musclesim.native.lanes.emit_lanes`), whose cost per lane is a fraction of the scalar
step's. Two more savings, both exact:

* prefix sharing: perturbing z_i changes the controls only on rows [a_i, b_i) of the grid (a
  linear nodal value acts on its two neighbouring node intervals, Eq. 23), so up to a_i the
  perturbed trajectory is the base trajectory; lanes are sorted by a_i and a block of L lanes
  starts from the base state at its first a_i (the base itself is lane 0 of the first block,
  integrated by the same kernel, so base and perturbed values carry the same rounding);
* event stopping: each lane stops at its own first sign change of the event signal (F_v: the
  lift-off), and a block stops when all its lanes have; perturbations whose rows start after the
  base lift-off change nothing before it and are zero without integrating.

Blocks after the first run on ``threads`` Python threads (ctypes releases the GIL).
The perturbed controls are C(z) + δ ∂C/∂z_i with the exact (sparse) Jacobian of the control
map — identical to C(z + δ e_i) for the linear nodal parameterisation, which is affine in z.
"""

from __future__ import annotations

import ctypes
import logging
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .compiled import build_library, cpu_key
from .lanes import FAST_FLAGS, emit_lanes

log = logging.getLogger("musclesim.native.lane_fd")

#: The lane kernel is compiled on its own with -ffast-math (libmvec's vector exp/sin/cos,
#: 390 vs 530 ns per trajectory-step with exact arithmetic; musclesim.native.lanes), the driver
#: without it (its finiteness checks must stay), and the library is linked without it (no
#: flush-to-zero for the process). The base and every perturbation use the same kernel.
KERNEL_FLAGS: tuple[str, ...] = FAST_FLAGS
DRIVER_FLAGS: tuple[str, ...] = ("-O2",)

_DRIVER = r"""
#define L {lanes}
#define NY {ny}
#define NC {nc}
#define NO {no}
#define NREC {nrec}

static const int REC_ROWS[NREC] = {{{rec_rows}}};

/* One block of L lanes from grid point s. lp[l]: perturbation id of lane l (-1: idle).
   Perturbation p uses rows D[poff[p] + (k - pa[p]) * NC ...] for pa[p] <= k < pb[p], else Cb.
   write_base: lane 0 is the base; its states and signals go to Yb, Ob (read otherwise).
   Per perturbation: kc[p] = crossing grid point (-1: none / not finite), rec[p] = signals REC_ROWS
   at k-1 then at k. */
CASADI_SYMBOL_EXPORT int ms_lane_block(int N, int s, const int* lp, const int* pa, const int* pb,
                                       const long long* poff, const double* D, const double* Cb,
                                       double* Yb, double* Ob, int write_base, int stop,
                                       int* kc, double* rec) {{
  double xa[NY * L], xb[NY * L], c[NC * L], o[NO * L];
  double *x = xa, *xn = xb;
  double prev[NREC * L], prev_stop[L];
  int done[L], active = 0;
  for (int l = 0; l < L; ++l) {{
    done[l] = lp[l] < 0;
    active += !done[l];
    if (lp[l] >= 0) kc[lp[l]] = -1;
    for (int j = 0; j < NY; ++j) x[j * L + l] = Yb[(size_t)s * NY + j];
    prev_stop[l] = s > 0 && stop >= 0 ? Ob[(size_t)(s - 1) * NO + stop] : 0.0;
    for (int r = 0; r < NREC; ++r)
      prev[r * L + l] = s > 0 ? Ob[(size_t)(s - 1) * NO + REC_ROWS[r]] : 0.0;
  }}
  const double* arg[2] = {{x, c}};
  double* res[2] = {{xn, o}};
  for (int k = s; k < N && active > 0; ++k) {{
    for (int l = 0; l < L; ++l) {{
      int p = lp[l];
      const double* src = (p >= 0 && k >= pa[p] && k < pb[p])
          ? D + poff[p] + (size_t)(k - pa[p]) * NC : Cb + (size_t)k * NC;
      for (int j = 0; j < NC; ++j) c[j * L + l] = src[j];
    }}
    arg[0] = x;
    res[0] = xn;
    {kernel}(arg, res, 0);  /* work variables are the kernel's locals */
    if (write_base) {{
      for (int j = 0; j < NY; ++j) Yb[(size_t)(k + 1) * NY + j] = xn[j * L];
      for (int j = 0; j < NO; ++j) Ob[(size_t)k * NO + j] = o[j * L];
    }}
    for (int l = 0; l < L; ++l) {{
      if (done[l]) continue;
      int p = lp[l];
      /* stop < 0: no event; the last step's outputs are recorded */
      double f = o[(stop >= 0 ? stop : REC_ROWS[0]) * L + l];
      /* a non-finite state reaches the signals (F_v depends on every state) one step later */
      if (!isfinite(f)) {{ done[l] = 1; --active; continue; }}
      if (stop >= 0 ? (k > 0 && prev_stop[l] > 0 && f <= 0) : (k == N - 1)) {{
        kc[p] = k;
        for (int r = 0; r < NREC; ++r) {{
          rec[(size_t)p * 2 * NREC + r] = prev[r * L + l];
          rec[(size_t)p * 2 * NREC + NREC + r] = o[REC_ROWS[r] * L + l];
        }}
        done[l] = 1;
        --active;
        continue;
      }}
      prev_stop[l] = f;
      for (int r = 0; r < NREC; ++r) prev[r * L + l] = o[REC_ROWS[r] * L + l];
    }}
    double* t = x;  /* the new state becomes the current one: swap the buffers */
    x = xn;
    xn = t;
  }}
  return 0;
}}
"""


class LaneFD:
    """Forward-difference sweeps of ``step(y, c) -> (y_next, o)`` on SIMD lanes, each lane
    stopped at its first sign change (> 0 to ≤ 0) of signal ``stop_row`` (``-1``: no event,
    every lane runs to the last step, whose outputs are recorded).

    :meth:`run` returns, for the base and every perturbation, the crossing grid point and the
    signals ``rec_rows`` at the two grid points around it; the caller interpolates its objective
    there (as :meth:`musclesim.ocp.step_shooting.StepShooting.lane_differences` does).
    """

    def __init__(self, step: Any, *, lanes: int, stop_row: int, rec_rows: tuple[int, ...],
                 threads: int | None = None,
                 kernel_flags: tuple[str, ...] = KERNEL_FLAGS) -> None:
        import casadi as ca

        self.ny, self.nc, self.no = step.nnz_in(0), step.nnz_in(1), step.nnz_out(1)
        self.lanes, self.stop_row, self.rec_rows = lanes, stop_row, tuple(rec_rows)
        self.threads = threads or max(1, len(os.sched_getaffinity(0)))
        kname = f"lanes_{step.name()}"
        kernel = emit_lanes(step, kname, lanes)
        head = f"static void {kname}("
        if head not in kernel:
            raise RuntimeError(f"unexpected lane kernel signature (no '{head}')")
        kernel = "#include <math.h>\n" + kernel.replace(head, f"void {kname}(", 1)
        driver = ("#include <math.h>\n#include <string.h>\n#include <stdlib.h>\n"
                  "#define CASADI_SYMBOL_EXPORT __attribute__((visibility(\"default\")))\n"
                  f"void {kname}(const double* const* arg, double* const* res, double* w);\n"
                  + _DRIVER.format(lanes=lanes, ny=self.ny, nc=self.nc, no=self.no,
                                   nrec=len(rec_rows), rec_rows=", ".join(map(str, rec_rows)),
                                   kernel=kname))
        self.library = build_library(
            [(kernel, (*kernel_flags, "-fvisibility=hidden")), (driver, DRIVER_FLAGS)],
            f"lanefd_{step.name()}_{lanes}", key_extra=ca.__version__ + cpu_key())
        self._lib = ctypes.CDLL(str(self.library))
        ip, dp = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
        self._lib.ms_lane_block.argtypes = [
            ctypes.c_int, ctypes.c_int, ip, ip, ip, ctypes.POINTER(ctypes.c_longlong), dp, dp,
            dp, dp, ctypes.c_int, ctypes.c_int, ip, dp]
        self._lib.ms_lane_block.restype = ctypes.c_int
        self.lane_steps = 0  # lane-steps integrated by the last run (incl. idle lanes)

    def run(self, y0: np.ndarray, Cb: np.ndarray, windows: list[tuple[int, int, np.ndarray]]
            ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate the base (controls ``Cb``, (N, nc)) and every perturbation.

        ``windows[p] = (a, b, rows)``: perturbation p uses ``rows`` ((b − a, nc)) instead of
        ``Cb[a:b]``. Returns (kc (P + 1,), rec (P + 1, 2, len(rec_rows))); entry 0 is the base;
        kc = −1 where a lane never crossed or became non-finite, −2 where it was not integrated:
        perturbations that start after the base crossing k (a > k: the signals up to k do not
        see them), and all of them when the base does not cross.
        """
        L = self.lanes
        Cb = np.ascontiguousarray(Cb, float)
        N = Cb.shape[0]
        P = len(windows) + 1
        pa = np.full(P, N, np.intc)
        pb = np.full(P, N, np.intc)
        poff = np.zeros(P, np.longlong)
        blocks, off = [np.zeros((0, self.nc))], 0
        for p, (a, b, rows) in enumerate(windows, start=1):
            rows = np.asarray(rows, float).reshape(b - a, self.nc)
            pa[p], pb[p], poff[p] = a, b, off
            blocks.append(rows)
            off += rows.size
        D = np.ascontiguousarray(np.concatenate(blocks, axis=0)) if off else np.zeros(1)
        kc = np.full(P, -2, np.intc)
        rec = np.full((P, 2, len(self.rec_rows)), np.nan)
        Yb = np.zeros((N + 1, self.ny))
        Yb[0] = np.asarray(y0, float)
        Ob = np.zeros((N, self.no))
        # lane order: base first, then by first differing row (ties keep the variable order)
        order = np.concatenate([[0], 1 + np.argsort(pa[1:], kind="stable")])
        ip, dp = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
        kc_p, rec_p = kc.ctypes.data_as(ip), rec.ctypes.data_as(dp)
        args = (pa.ctypes.data_as(ip), pb.ctypes.data_as(ip),
                poff.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)), D.ctypes.data_as(dp),
                Cb.ctypes.data_as(dp), Yb.ctypes.data_as(dp), Ob.ctypes.data_as(dp))

        def lanes_of(ids) -> np.ndarray:
            lp = np.full(L, -1, np.intc)
            lp[:len(ids)] = ids
            return lp

        def block(lp: np.ndarray, write_base: int = 0) -> int:
            """Integrate one block from its first lane's first row (the first block, with the
            base in lane 0, from 0); returns the steps it ran."""
            s = 0 if write_base else int(pa[lp[0]])
            if self._lib.ms_lane_block(N, s, lp.ctypes.data_as(ip), *args, write_base,
                                       self.stop_row, kc_p, rec_p) != 0:
                raise RuntimeError("lane block failed")
            return max(int(kc[p]) if kc[p] >= 0 else N - 1 for p in lp if p >= 0) + 1 - s

        steps = [block(lanes_of(order[:L]), 1)]
        kb = int(kc[0])
        rest = [p for p in order[L:] if 0 <= kb and pa[p] <= kb]
        lps = [lanes_of(rest[i:i + L]) for i in range(0, len(rest), L)]
        if self.threads > 1 and len(lps) > 1:
            with ThreadPoolExecutor(self.threads) as pool:
                steps += list(pool.map(block, lps))
        else:
            steps += [block(lp) for lp in lps]
        self.lane_steps = L * int(sum(steps))
        return kc, rec
