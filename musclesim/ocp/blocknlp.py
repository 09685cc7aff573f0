"""A sparse NLP assembled from small repeated blocks with compiled exact derivatives.

A direct transcription's nonlinear functions are the same small function evaluated at many
points of a mesh: the dynamics at every collocation point, the path rows at every mesh point.
Written as one casadi graph over the whole mesh, the Jacobian and the Hessian of the
Lagrangian must be derived (and, expanded, re-derived) for the whole mesh every time the NLP is
built — for the jump at 100 intervals that took 46 s before the first iteration, and the graph's
Hessian then cost 0.16 s an iteration in casadi's virtual machine.

Here the NLP is instead

    f(w) = c' w + p' r(w),        g(w) = S w + P r(w),        r = [vec R_1, vec R_2, ...],

where R_b = [phi_b(z_b1, q_b1), ..., phi_b(z_bK, q_bK)] are the outputs of block b at its K
instances, each instance's input an affine function z_bi = A_bi w + a_bi of the decision
vector, q_bi constant parameters; S, P, c, p constant. A block's phi, its Jacobian and the
lower triangle of the Hessian of lambda' phi are derived once on the block's few inputs,
compiled to C (cached per machine by :func:`musclesim.native.compiled.build_library`; the casadi
virtual machine where no compiler is found), and mapped over the instances. The NLP's
Jacobian and Hessian are then constant sparse linear maps of the blocks' derivative values,

    dg/dw = S + P blkdiag(J_bi) A,        d2L/dw2 = A' blkdiag(H_bi(lambda_bi)) A,
    lambda_r = P' lambda_g + p sigma,

precomputed here as index maps, so IPOPT gets the exact sparse derivatives at the cost of the
blocks alone. Constant variable and constraint scalings are folded into A, S, P and c.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

log = logging.getLogger("musclesim.ocp")

#: gcc flags of the quick build of the blocks: the jump's 4.4 MB of derivative code compiles in
#: ~6 s at -O0 (one file per function, as many at once as there are cores) against ~90 s at
#: -O1; an iteration at N = 100 then spends 0.04 s in the blocks against 0.013 s (IPOPT's
#: linear algebra: ~0.16 s).
BLOCK_FLAGS = ("-O0",)
#: ... and the optimised build, made on a background thread after the first quick one and used
#: by every NLP built once it exists (its derivatives cost 3x less per iteration).
OPTIMISED_FLAGS = ("-O1",)


@dataclass
class Block:
    """One block: ``fn(z, q) -> r`` (casadi SX Function, z (nz,), q (nq,), r (nr,)) at K
    instances; ``A`` (K nz, nw) sparse and ``a`` (K nz,) give the instances' inputs
    z_i = A[i nz:(i+1) nz] w + a[i nz:(i+1) nz]; ``Q`` (nq, K) their parameters."""

    name: str
    fn: Any
    A: sp.csr_matrix
    a: np.ndarray
    Q: np.ndarray

    @property
    def K(self) -> int:
        return int(self.Q.shape[1])

    @property
    def nz(self) -> int:
        return int(self.fn.nnz_in(0))

    @property
    def nr(self) -> int:
        return int(self.fn.nnz_out(0))


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, s + c) for every (s, c)."""
    counts = np.asarray(counts, np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(np.asarray(starts, np.int64), counts) + (np.arange(total) - first)


def _expand_rows(M: sp.csr_matrix, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each requested row of M, its nonzeros: (position in ``rows``, column, value)."""
    rows = np.asarray(rows, np.int64)
    counts = np.diff(M.indptr)[rows]
    idx = _ranges(M.indptr[rows], counts)
    return np.repeat(np.arange(rows.size), counts), M.indices[idx], M.data[idx]


class _LinearMap:
    """A sparse matrix whose nonzeros are ``const + M @ s`` for a source vector s."""

    def __init__(self, shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray,
                 src: np.ndarray, coef: np.ndarray, const: sp.spmatrix | None = None, *,
                 n_src: int) -> None:
        keys = np.asarray(cols, np.int64) * shape[0] + np.asarray(rows, np.int64)
        if const is not None:
            cc = const.tocoo()
            ckeys = cc.col.astype(np.int64) * shape[0] + cc.row
        else:
            ckeys = np.zeros(0, np.int64)
        uniq, inv = np.unique(np.concatenate([keys, ckeys]), return_inverse=True)
        self.rows = (uniq % shape[0]).astype(np.int64)
        self.cols = (uniq // shape[0]).astype(np.int64)  # column-major: casadi's nonzero order
        self.shape = shape
        self.nnz = uniq.size
        self.M = sp.csr_matrix((coef, (inv[:keys.size], np.asarray(src, np.int64))),
                               shape=(self.nnz, n_src))
        self.const = np.zeros(self.nnz)
        if const is not None:
            np.add.at(self.const, inv[keys.size:], cc.data)

    def sparsity(self):
        import casadi as ca

        return ca.Sparsity.triplet(self.shape[0], self.shape[1], self.rows.tolist(),
                                   self.cols.tolist())


class BlockNLP:
    """The NLP of the module docstring; ``S`` (ng, nw), ``P`` (ng, nr_all), ``c`` (nw,),
    ``p`` (nr_all,) with r ordered block by block, instance-major within a block."""

    def __init__(self, blocks: list[Block], nw: int, S: sp.spmatrix, P: sp.spmatrix,
                 c: np.ndarray, p: np.ndarray, *, compile: bool = True, label: str = "nlp"
                 ) -> None:
        import casadi as ca

        self.blocks, self.nw = blocks, nw
        self.S, self.P = sp.csr_matrix(S), sp.csr_matrix(P)
        self.c, self.p = np.asarray(c, float), np.asarray(p, float)
        self.ng = self.S.shape[0]
        self.r_off = np.cumsum([0] + [b.nr * b.K for b in blocks])
        t0 = time.perf_counter()
        # --- per block: phi, the nonzeros of its Jacobian and of the lower triangle of the
        # Hessian of lambda' phi
        self._fns = []
        self._patterns = []
        for b in blocks:
            z = ca.SX.sym("z", b.nz)
            q = ca.SX.sym("q", b.fn.nnz_in(1))
            lam = ca.SX.sym("lam", b.nr)
            r = b.fn(z, q)
            Jr = ca.jacobian(r, z)
            H = ca.tril(ca.hessian(ca.dot(lam, r), z)[0])
            jsp, hsp = Jr.sparsity(), H.sparsity()
            self._patterns.append(tuple(np.array(v, np.int64) for v in (*jsp.get_triplet(),
                                                                         *hsp.get_triplet())))
            nzJ = ca.vertcat(*Jr.nonzeros()) if Jr.nnz() else ca.SX(0, 1)
            nzH = ca.vertcat(*H.nonzeros()) if H.nnz() else ca.SX(0, 1)
            opts = {"cse": True}
            self._fns.append((ca.Function(f"{label}_{b.name}_f", [z, q], [r], opts),
                              ca.Function(f"{label}_{b.name}_j", [z, q], [nzJ], opts),
                              ca.Function(f"{label}_{b.name}_h", [z, q, lam], [nzH], opts)))
        self.derive_time = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.compiled = False
        if compile:
            self._fns = self._compile(self._fns, label)
        self.compile_time = time.perf_counter() - t0
        self._maps()

    # --- compilation ---------------------------------------------------------------------
    @staticmethod
    def _compile(fns: list, label: str) -> list:
        """The blocks as compiled externals: the optimised library when this machine has it,
        else a quick -O0 build now and the optimised one in the background for later NLPs
        (:func:`musclesim.native.compiled.build_staged`); the casadi VM when compiling fails."""
        import casadi as ca

        from musclesim.native.compiled import build_staged, compilation_enabled

        if not compilation_enabled():
            return fns
        try:
            sources = []
            for trio in fns:
                for f in trio:
                    cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
                    cg.add(f)
                    sources.append(cg.dump())
            lib, _ = build_staged([(src, OPTIMISED_FLAGS) for src in sources],
                                  f"{label}_blocks", key_extra=ca.__version__,
                                  quick=[(src, BLOCK_FLAGS) for src in sources])
            return [tuple(ca.external(f.name(), str(lib)) for f in trio) for trio in fns]
        except Exception as exc:  # noqa: BLE001 - any failure falls back to the VM
            log.warning("%s: compiling the blocks failed (%s: %s); using the casadi VM", label,
                        type(exc).__name__, exc)
            return fns

    # --- the constant index maps ----------------------------------------------------------
    def _maps(self) -> None:
        """The Jacobian, gradient and Hessian as linear maps of the blocks' derivative values
        (unscaled triplets (row, column, source, coefficient); :meth:`functions` folds the
        scales in)."""
        Pt = self.P.T.tocsr()  # (nr_all, ng): block output -> the constraint rows it enters
        pt = sp.csr_matrix(self.p.reshape(-1, 1))  # (nr_all, 1): block output -> objective
        J, G, H = [], [], []
        offJ = offH = 0
        for k, (b, (ri, ci, hri, hci)) in enumerate(zip(self.blocks, self._patterns,
                                                          strict=True)):
            K, nz, nr = b.K, b.nz, b.nr
            A = b.A.tocsr()
            nJ, nH = ri.size, hri.size
            inst = np.repeat(np.arange(K), nJ)
            e = offJ + np.arange(K * nJ)
            r_glob = self.r_off[k] + inst * nr + np.tile(ri, K)
            z_glob = inst * nz + np.tile(ci, K)
            for target, out in ((Pt, J), (pt, G)):
                pos, row, pval = _expand_rows(target, r_glob)
                pos2, col, aval = _expand_rows(A, z_glob[pos])
                out.append((row[pos2], col, e[pos][pos2], pval[pos2] * aval))
            # Hessian A' H A: every lower-triangle nonzero (a >= b) of an instance's H pairs
            # each nonzero of A's row a with each of A's row b; kept in the upper triangle
            inst = np.repeat(np.arange(K), nH)
            eh = offH + np.arange(K * nH)
            za = inst * nz + np.tile(hri, K)
            zb = inst * nz + np.tile(hci, K)
            pa, wa, va = _expand_rows(A, za)
            cnt_b = np.diff(A.indptr)[zb[pa]]
            ia = np.repeat(np.arange(pa.size), cnt_b)
            ib = _ranges(A.indptr[zb[pa]], cnt_b)
            p_, q_ = wa[ia], A.indices[ib]
            coef = va[ia] * A.data[ib]
            diag = (za == zb)[pa[ia]]
            keep = ~diag | (p_ <= q_)  # a == b: both orders are enumerated, keep one
            coef = coef * np.where(~diag & (p_ == q_), 2.0, 1.0)  # a > b onto w's diagonal
            H.append((np.minimum(p_, q_)[keep], np.maximum(p_, q_)[keep], eh[pa[ia]][keep],
                      coef[keep]))
            offJ += K * nJ
            offH += K * nH

        def cat(parts: list, i: int) -> np.ndarray:
            return np.concatenate([q[i] for q in parts]) if parts else np.zeros(0)

        self._J = tuple(cat(J, i) for i in range(4))
        self._G = tuple(cat(G, i) for i in range(4))
        self._H = tuple(cat(H, i) for i in range(4))
        self.nJ_src, self.nH_src = offJ, offH

    # --- casadi functions for IPOPT -------------------------------------------------------
    def functions(self, D: np.ndarray, gs: np.ndarray, *, parallel: str = "serial") -> dict:
        """The NLP in the scaled variables wh = w / D with constraints gs * g: a dict with the
        nlpsol problem (``x``, ``f``, ``g``) and the options ``grad_f``, ``jac_g``,
        ``hess_lag`` (exact, from the blocks)."""
        import casadi as ca

        D, gs = np.asarray(D, float), np.asarray(gs, float)
        nw, ng = self.nw, self.ng
        wh = ca.MX.sym("wh", nw)
        w = ca.DM(D) * wh
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
        Ps = sp.diags(gs) @ self.P
        lam_r = ca.DM(sp_to_dm(Ps.T.tocsc())) @ lam_g + ca.DM(self.p) * lam_f \
            if self.P.shape[1] else ca.MX(0, 1)
        R, SJ, SH = [], [], []
        for k, (b, (F, Jf, Hf)) in enumerate(zip(self.blocks, self._fns, strict=True)):
            Z = ca.reshape(ca.DM(sp_to_dm(b.A.tocsc())) @ w + ca.DM(b.a), b.nz, b.K)
            Q = ca.DM(b.Q)
            R.append(ca.vec(_mapped(F, b.K, parallel)(Z, Q)))
            SJ.append(ca.vec(_mapped(Jf, b.K, parallel)(Z, Q)))
            Lam = ca.reshape(lam_r[int(self.r_off[k]):int(self.r_off[k + 1])], b.nr, b.K)
            SH.append(ca.vec(_mapped(Hf, b.K, parallel)(Z, Q, Lam)))
        r = ca.vertcat(*R)
        sJ, sH = ca.vertcat(*SJ), ca.vertcat(*SH)
        f = ca.dot(ca.DM(self.c), w) + ca.dot(ca.DM(self.p), r)
        g = ca.DM(gs) * (ca.DM(sp_to_dm(self.S.tocsc())) @ w +
                         ca.DM(sp_to_dm(self.P.tocsc())) @ r)
        # Jacobian nonzeros: gs[row] (S + P blkdiag(J) A)[row, col] D[col]
        jr, jc, js, jv = self._J
        Ss = (sp.diags(gs) @ self.S @ sp.diags(D)).tocoo()
        jm = _LinearMap((ng, nw), jr, jc, js, jv * gs[jr.astype(int)] * D[jc.astype(int)],
                        const=Ss, n_src=self.nJ_src)
        jac = ca.MX(jm.sparsity(), ca.DM(jm.const) + ca.DM(sp_to_dm(jm.M.tocsc())) @ sJ)
        _, gc, gsrc, gv = self._G
        gm = _LinearMap((nw, 1), gc, np.zeros_like(gc), gsrc, gv * D[gc.astype(int)],
                        const=sp.coo_matrix((D * self.c).reshape(-1, 1)), n_src=self.nJ_src)
        grad = ca.densify(ca.MX(gm.sparsity(), ca.DM(gm.const) +
                                ca.DM(sp_to_dm(gm.M.tocsc())) @ sJ))
        hr, hc, hs, hv = self._H
        hm = _LinearMap((nw, nw), hr, hc, hs, hv * D[hr.astype(int)] * D[hc.astype(int)],
                        n_src=self.nH_src)
        hess = ca.MX(hm.sparsity(), ca.DM(sp_to_dm(hm.M.tocsc())) @ sH)
        p = ca.MX.sym("p", 0)
        return {"nlp": {"x": wh, "f": f, "g": g},
                "grad_f": ca.Function("grad_f", [wh, p], [f, grad]),
                "jac_g": ca.Function("jac_g", [wh, p], [g, jac]),
                "hess_lag": ca.Function("hess_lag", [wh, p, lam_f, lam_g], [hess]),
                "fg": ca.Function("fg", [wh], [f, g])}


def sp_to_dm(M: sp.spmatrix):
    """A scipy sparse matrix as a casadi DM with the same sparsity."""
    import casadi as ca

    M = sp.csc_matrix(M)
    M.sort_indices()
    spc = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(spc, M.data.tolist())


def _mapped(fn: Any, K: int, parallel: str) -> Any:
    """``fn`` over K columns: serially, or on two threads (``parallel="thread"``)."""
    return fn.map(K) if parallel == "serial" else fn.map(K, parallel, 2)
