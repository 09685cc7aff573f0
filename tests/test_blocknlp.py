"""The block-assembled NLP (musclesim.ocp.blocknlp) against casadi's own derivatives of the
same NLP written out in full: objective, constraints, gradient, Jacobian and the upper
triangle of the Hessian of the Lagrangian, with variable and constraint scalings."""

import numpy as np
import pytest
import scipy.sparse as sp

ca = pytest.importorskip("casadi")

from musclesim.ocp.blocknlp import Block, BlockNLP  # noqa: E402


def _problem(rng):
    nw = 9
    z = ca.SX.sym("z", 3)
    q = ca.SX.sym("q", 1)
    fn1 = ca.Function("b1", [z, q], [ca.vertcat(ca.sin(z[0] * z[1]) + q * z[2] ** 2,
                                                z[0] * ca.exp(z[2]))])
    z2 = ca.SX.sym("z", 2)
    fn2 = ca.Function("b2", [z2, ca.SX.sym("q", 0)],
                      [ca.vertcat(z2[0] ** 3 * z2[1], ca.cos(z2[1]), z2[0])])
    K1, K2 = 4, 3
    blocks = [Block("b1", fn1, sp.random(K1 * 3, nw, density=0.3, random_state=1, format="csr"),
                    rng.normal(size=K1 * 3), rng.normal(size=(1, K1))),
              Block("b2", fn2, sp.random(K2 * 2, nw, density=0.4, random_state=2, format="csr"),
                    rng.normal(size=K2 * 2), np.zeros((0, K2)))]
    nr, ng = 2 * K1 + 3 * K2, 5
    S = sp.random(ng, nw, density=0.3, random_state=3)
    P = sp.random(ng, nr, density=0.3, random_state=4)
    c = rng.normal(size=nw)
    p = rng.normal(size=nr) * (rng.random(nr) < 0.5)
    return blocks, nw, S, P, c, p


def _reference(blocks, nw, S, P, c, p, D, gs):
    w = ca.SX.sym("w", nw)
    r = []
    for b in blocks:
        for i in range(b.K):
            rows = slice(i * b.nz, (i + 1) * b.nz)
            r.append(b.fn(ca.DM(b.A[rows].toarray()) @ w + b.a[rows], b.Q[:, i]))
    r = ca.vertcat(*r)
    wh = ca.SX.sym("wh", nw)
    f = ca.substitute(ca.dot(c, w) + ca.dot(p, r), w, D * wh)
    g = gs * ca.substitute(ca.DM(S.toarray()) @ w + ca.DM(P.toarray()) @ r, w, D * wh)
    lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg", g.shape[0])
    return ca.Function("ref", [wh, lf, lg], [f, g, ca.gradient(f, wh), ca.jacobian(g, wh),
                                             ca.hessian(lf * f + ca.dot(lg, g), wh)[0]])


@pytest.mark.parametrize("compile", [False, True])
def test_block_nlp_derivatives_equal_casadi_ad_of_the_full_nlp(compile):
    rng = np.random.default_rng(0)
    blocks, nw, S, P, c, p = _problem(rng)
    nlp = BlockNLP(blocks, nw, S, P, c, p, compile=compile, label="test")
    D, gs = rng.uniform(0.5, 2.0, nw), rng.uniform(0.5, 2.0, S.shape[0])
    fns = nlp.functions(D, gs)
    ref = _reference(blocks, nw, S, P, c, p, D, gs)
    for _ in range(3):
        x, lf, lg = rng.normal(size=nw), rng.normal(), rng.normal(size=S.shape[0])
        f0, g0, gr0, J0, H0 = (np.array(ca.densify(v)) for v in ref(x, lf, lg))
        f1, g1 = fns["fg"](x)
        _, gr1 = fns["grad_f"](x, [])
        _, J1 = fns["jac_g"](x, [])
        H1 = np.array(ca.densify(fns["hess_lag"](x, [], lf, lg)))
        np.testing.assert_allclose(float(f1), f0.item(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(g1).ravel(), g0.ravel(), atol=1e-12)
        np.testing.assert_allclose(np.array(gr1).ravel(), gr0.ravel(), atol=1e-12)
        np.testing.assert_allclose(np.array(ca.densify(J1)), J0, atol=1e-12)
        np.testing.assert_allclose(H1, np.triu(H0), atol=1e-11)
        assert not np.any(np.tril(H1, -1))
