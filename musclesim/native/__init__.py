"""Compiled kernels and the grid loops built on them (issue 5).

* :mod:`.compiled` — C code generation of casadi Functions, the system compiler, the per-machine
  cache (``$MUSCLESIM_CACHE``) and ``MUSCLESIM_COMPILE=0``;
* :mod:`.sweeps` — forward and reverse (adjoint) sweeps of a fixed-step map as C loops: the
  evaluation and the exact gradient of the jump's shooting map;
* :mod:`.lanes` — SIMD lane kernels: one casadi SX Function on 8 inputs at once (AVX-512);
* :mod:`.lane_fd` — forward differences with the perturbed trajectories on lanes;

"""
