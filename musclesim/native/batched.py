"""A casadi Function evaluated over many rows of inputs in one compiled C loop.

``Function.map`` evaluates a Function over columns too, but reading its (large) outputs back
into numpy goes through casadi's Python element lists, which for the jump's step Jacobians at
4201 grid points costs ~0.9 s. Here a small C driver loops over the rows and writes every
(densified) output straight into numpy arrays (one row per evaluation). The library is cached
per machine; the first use on a machine runs a quick unoptimised build while the optimised one
compiles in the background (:func:`musclesim.native.compiled.build_staged`).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from .compiled import DEFAULT_FLAGS, build_staged

_DRIVER = r"""
#include <string.h>
/* rows k = 0..n-1: inputs X[k] (the inputs' nonzeros one after the other, NIN in all), outputs
   Y[k] (NOUT), each a dense row of doubles */
CASADI_SYMBOL_EXPORT int ms_batch(int n, const double* X, double* Y) {{
  const casadi_real* arg[{sz_arg} + 1];
  casadi_real* res[{sz_res} + 1];
  casadi_int iw[{sz_iw} + 1];
  casadi_real w[{sz_w} + 1];
  static const int in_off[] = {{{in_off}}};
  static const int out_off[] = {{{out_off}}};
  for (int k = 0; k < n; ++k) {{
    for (int i = 0; i < {n_in}; ++i) arg[i] = X + (long)k * {nin} + in_off[i];
    for (int j = 0; j < {n_out}; ++j) res[j] = Y + (long)k * {nout} + out_off[j];
    if ({name}(arg, res, iw, w, 0)) return k;
  }}
  return n;
}}
"""


class BatchedFunction:
    """``fn`` (dense inputs, outputs densified here) over rows: :meth:`__call__` takes one
    array (n, sum of input sizes) and returns the outputs, each (n, rows, cols) in casadi's
    column-major order reshaped to (rows, cols)."""

    def __init__(self, fn: Any, *, flags: tuple[str, ...] = DEFAULT_FLAGS) -> None:
        import casadi as ca

        ins = [ca.MX.sym(f"i{i}", fn.sparsity_in(i)) for i in range(fn.n_in())]
        outs = fn(*ins)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        dense = ca.Function(f"{fn.name()}_dense", ins, [ca.densify(o) for o in outs])
        dense = dense.expand() if fn.is_a("SXFunction") else dense
        self.in_sizes = [dense.nnz_in(i) for i in range(dense.n_in())]
        self.out_shapes = [(dense.size1_out(j), dense.size2_out(j))
                           for j in range(dense.n_out())]
        out_sizes = [r * c for r, c in self.out_shapes]
        self.nin, self.nout = sum(self.in_sizes), sum(out_sizes)
        in_off = np.cumsum([0, *self.in_sizes[:-1]]).astype(int)
        out_off = np.cumsum([0, *out_sizes[:-1]]).astype(int)
        cg = ca.CodeGenerator(f"{dense.name()}.c", {"with_header": False})
        cg.add(dense)
        src = cg.dump() + _DRIVER.format(
            sz_arg=dense.sz_arg(), sz_res=dense.sz_res(), sz_iw=dense.sz_iw(),
            sz_w=dense.sz_w(), in_off=", ".join(map(str, in_off)),
            out_off=", ".join(map(str, out_off)), n_in=dense.n_in(), n_out=dense.n_out(),
            nin=self.nin, nout=self.nout, name=dense.name())
        # a quick -O0 build at once and the optimised one in the background (multiple shooting's
        # step Jacobian: 1 MB of C, 22 s at -O2, which paused the run before its first iteration)
        lib, self.upgrade = build_staged(src, f"batch_{dense.name()}", flags=flags,
                                         key_extra=ca.__version__)
        self._load(lib)
        self._out_off = out_off
        self._out_sizes = out_sizes

    def _load(self, lib) -> None:
        self._lib = ctypes.CDLL(str(lib))
        dp = ctypes.POINTER(ctypes.c_double)
        self._lib.ms_batch.argtypes = [ctypes.c_int, dp, dp]
        self._lib.ms_batch.restype = ctypes.c_int
        self.library = lib

    def __call__(self, X: np.ndarray) -> list[np.ndarray]:
        if self.upgrade is not None and self.upgrade.exists():  # the optimised build is ready
            self._load(self.upgrade)
            self.upgrade = None
        X = np.ascontiguousarray(X, float)
        n = X.shape[0]
        if X.shape != (n, self.nin):
            raise ValueError(f"inputs have shape {X.shape}, expected (n, {self.nin})")
        Y = np.empty((n, self.nout))
        dp = ctypes.POINTER(ctypes.c_double)
        done = self._lib.ms_batch(n, X.ctypes.data_as(dp), Y.ctypes.data_as(dp))
        if done != n:
            raise RuntimeError(f"batched evaluation failed at row {done}")
        out = []
        for off, size, (r, c) in zip(self._out_off, self._out_sizes, self.out_shapes,
                                     strict=True):
            out.append(Y[:, off:off + size].reshape(n, c, r).transpose(0, 2, 1))
        return out
