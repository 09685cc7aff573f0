"""IPOPT through casadi ``nlpsol`` on the compiled shooting graph (backend="casadi").

The NLP is the scaled one (z = D zhat, Jhat = sJ J, chat = sc c; :mod:`musclesim.ocp.scaling`)
with exact first derivatives by algorithmic differentiation and a limited-memory Hessian.
IPOPT's own line search backs off from points where the graph evaluates to NaN or inf (an
"invalid number" is a rejected trial point), which is the step-size safeguard on this path.
Progress lines and checkpoints are written from an iteration callback; resuming warm-starts from
the last checkpointed iterate (IPOPT's internal state is not replayed).
"""

from __future__ import annotations

import logging

import numpy as np

from musclesim.ocp.nlp import NLPOutcome, Progress

log = logging.getLogger("musclesim.ocp")


def _callback_class():
    import casadi as ca

    class IterationCallback(ca.Callback):
        def __init__(self, nx: int, ng: int, fn) -> None:
            ca.Callback.__init__(self)
            self.nx, self.ng, self.fn = nx, ng, fn
            self.error: BaseException | None = None
            self.calls = 0
            self.construct("iteration_callback", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(self.nx)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(self.ng)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            self.calls += 1
            if self.calls == 1:  # IPOPT reports iteration 0 (the initial point) too
                return [0]
            try:
                self.fn(np.asarray(arg[0], float).reshape(-1))
            except BaseException as exc:  # noqa: BLE001 - re-raised after IPOPT returns
                self.error = exc
                return [1]  # non-zero asks IPOPT to stop
            return [0]

    return IterationCallback


def run_ipopt(tr, shooting, ev, progress: Progress, zhat0: np.ndarray, D: np.ndarray,
              sJ: float, sc: np.ndarray) -> NLPOutcome:
    """Solve the scaled NLP with IPOPT (casadi backend only)."""
    import casadi as ca

    method = tr.method
    if progress.checkpoint is not None and progress.checkpoint.iterations:
        last = progress.checkpoint.iterations[-1]
        zhat0 = np.asarray(last["z"], float) / D
        progress.iteration = int(last["iteration"])
        progress.n_replayed_iterations = 0
        progress.prev = zhat0.copy()
        log.info("ipopt: warm start from checkpointed iteration %d", progress.iteration)
    zs = ca.MX.sym("zhat", tr.nz)
    z_sym, J_sym, c_sym = shooting.symbolic()
    J, c = ca.Function("shoot", [z_sym], [J_sym, c_sym])(ca.DM(D) * zs)
    nlp = {"x": zs, "f": sJ * J, "g": ca.DM(sc) * c}
    cb = _callback_class()(tr.nz, tr.nc, progress)
    opts = {
        "ipopt.tol": method.tol,
        "ipopt.max_iter": method.max_iter,
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "iteration_callback": cb,
    }
    for key, value in (method.ipopt_options or {}).items():
        opts[key if "." in key or key in ("print_time",) else f"ipopt.{key}"] = value
    solver = ca.nlpsol("ocp", "ipopt", nlp, opts)
    lbg = np.concatenate([np.zeros(tr.n_eq), np.full(tr.nc - tr.n_eq, -np.inf)])
    res = solver(x0=zhat0, lbx=ev.lb_hat, ubx=ev.ub_hat, lbg=lbg, ubg=np.zeros(tr.nc))
    if cb.error is not None:
        raise cb.error
    stats = solver.stats()
    return NLPOutcome(zhat=np.asarray(res["x"], float).reshape(-1),
                      converged=bool(stats.get("success", False)),
                      message=f"ipopt: {stats.get('return_status', '?')}",
                      nit=int(stats.get("iter_count", progress.iteration)))
