"""Fast forward simulation: the whole fixed-step integration as one casadi Function call.

:func:`musclesim.integrate.simulate` drives the compiled Rosenbrock-W step of the casadi twin
from a Python loop: per step one Function call (~40 µs of call overhead and VM interpretation)
plus the
ground-force check. Here the loop itself is part of the graph: ``mapaccum`` repeats the step
``(x, u0, u1, h) -> x⁺`` (:attr:`SymbolicModel.rosenbrock_step`, followed by the slack-tendon
hold F_T ≥ 0 that ``simulate`` applies after each step) over a fixed grid of N steps, and a
``map`` of the twin's ``grf`` gives the vertical ground force at every grid point. One call
returns all N + 1 states. The step and ``grf`` are compiled to C (:mod:`musclesim.native.compiled`;
one library per model and scheme whatever N, cached); the loop over them stays in casadi's VM,
which costs nothing measurable next to the compiled step (2400 steps: 9 ms with the loop in the
VM, 11 ms with loop and ground force compiled as well; ``benchmarks/run.py``).

Controls are sampled at the grid points (the step ends), exactly where ``simulate`` samples
them, so the same excitation and step give the same numbers as
``simulate(..., scheme="rosenbrock")`` to round-off. Lift-off (F_v crossing 0 after being
positive, Eq. 35) is located afterwards on the grid by the same linear interpolation; the steps
past it are computed but discarded (the model has no flight phase).

>>> sim = FastSimulator(model, steps=2400)                 # doctest: +SKIP
>>> traj = sim.simulate(x0, excitation, t_final=1.2)       # doctest: +SKIP
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..native.compiled import compile_function
from ..trajectory import Trajectory

log = logging.getLogger("musclesim.integrate.fastsim")


@dataclass(frozen=True)
class GridResult:
    """States on the full grid, before lift-off truncation.

    t (N+1,), x (N+1, nx), u (N+1, nu), fv (N+1,) vertical ground force in N.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    fv: np.ndarray

    def liftoff(self) -> tuple[int, float] | None:
        """(k, s): F_v falls to 0 inside step k-1 -> k at fraction s (as ``simulate``), or None."""
        from .events import crossing

        return crossing(self.fv)


def sample_excitation(excitation: Callable[[float], Any] | Any, t: np.ndarray,
                      nu: int) -> np.ndarray:
    """Controls (nu, len(t)) at the times t from a callable, a constant or a (nu, len(t)) array."""
    if callable(excitation):
        return np.column_stack([np.asarray(excitation(float(tk)), float).reshape(nu)
                                for tk in t])
    u = np.asarray(excitation, float)
    if u.ndim == 2:
        if u.shape != (nu, t.size):
            raise ValueError(f"excitation array must be ({nu}, {t.size}), got {u.shape}")
        return u
    return np.repeat(np.broadcast_to(u, (nu,))[:, None], t.size, axis=1)


class FastSimulator:
    """A fixed-grid Rosenbrock-W simulation of ``model`` as one casadi Function (compiled step).

    Parameters
    ----------
    model : Model (its casadi twin provides the step and the ground force)
    steps : number of fixed steps N of every simulation; the step is t_final / N
    compile : True: generate C and compile it (falls back to the casadi VM with a warning if no
        compiler works); False: VM only
    scheme : "rosenbrock" (the semi-implicit ROS2 with the diagonal stiff Jacobian, as
        ``simulate`` and the CMJ shooting use) or "rosenbrock-exact" (the same ROS2 with the
        exact Jacobian, :mod:`musclesim.integrate.exact_rosenbrock`: ~2.5× the cost per step,
        ~20× more accurate on the jump)
    hold_slack : apply ``simulate``'s slack-tendon hold (F_T < 0 set to 0 after each step)

    ``function`` maps (x0 (nx,), U (nu, N+1), h) to (X (nx, N+1), F_v (1, N+1)); ``compiled``
    tells whether the step runs as C.
    """

    def __init__(self, model, steps: int, *, scheme: str = "rosenbrock", compile: bool = True,
                 hold_slack: bool = True) -> None:
        import casadi as ca

        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        self.model = model
        self.steps = int(steps)
        S = model.symbolic
        nx, nu = model.nx, model.nu
        if scheme == "rosenbrock":
            from .rosenbrock import RosenbrockW2
            from .schemes import casadi_namespace

            x = ca.SX.sym("x", nx)
            u0, u1 = ca.SX.sym("u0", nu), ca.SX.sym("u1", nu)
            h = ca.SX.sym("h")
            w2 = RosenbrockW2(diagonal=lambda t, x_, u_: S.stiff_diagonal(x_, u_))
            xn, f0 = w2.step_and_rate(lambda t, x_, u_: S.rhs(x_, u_), 0.0, x, [u0, u1], h,
                                      casadi_namespace())
            if hold_slack:
                f = model.slices["tendon_force"]
                xn = ca.vertcat(xn[: f.start], ca.fmax(xn[f], 0.0), xn[f.stop:])
            # F_v of the start state from the rate the step evaluated there (no extra
            # dynamics evaluation per grid point)
            fv0 = S.grf_from_accelerations(x, f0[model.slices["qdot"]])[1]
            step = ca.Function("fastsim_step_w2", [x, u0, u1, h], [xn, fv0], {"cse": True})
        elif scheme == "rosenbrock-exact":
            from .exact_rosenbrock import exact_rosenbrock_step

            step = exact_rosenbrock_step(model, hold_slack=hold_slack, with_grf=True)
        else:
            raise ValueError(f"scheme must be 'rosenbrock' or 'rosenbrock-exact', got '{scheme}'")
        self.scheme = scheme
        # Only the step and the ground force are compiled (one library per model and scheme,
        # whatever N); the VM's loop over the compiled step is as fast as a compiled loop.
        grf = S.grf
        if compile:
            step, grf = compile_function(step), compile_function(grf)
        self.compiled = compile and step.is_a("External")
        self.step_function = step
        N = self.steps
        X0 = ca.MX.sym("x0", nx)
        U = ca.MX.sym("U", nu, N + 1)
        H = ca.MX.sym("h")
        Xs, FVs = step.mapaccum("fastsim_steps", N)(X0, U[:, :N], U[:, 1:],
                                                    ca.repmat(H, 1, N))
        Xall = ca.horzcat(X0, Xs)
        fv = ca.horzcat(FVs, grf(Xs[:, N - 1])[1])  # the last state's F_v: one evaluation
        self.function = ca.Function("fastsim", [X0, U, H], [Xall, fv], ["x0", "U", "h"],
                                    ["X", "fv"])

    @classmethod
    def for_step(cls, model, t_final: float, dt: float = 5e-4, **kw: Any) -> FastSimulator:
        """The simulator with ``simulate``'s grid: N = ceil(t_final / dt) steps."""
        return cls(model, int(np.ceil(t_final / dt - 1e-9)), **kw)

    def grid(self, x0: np.ndarray, excitation, t_final: float) -> GridResult:
        """All N + 1 grid states over [0, t_final] (no lift-off truncation)."""
        N = self.steps
        h = t_final / N
        t = np.arange(N + 1) * h
        U = sample_excitation(excitation, t, self.model.nu)
        X, fv = self.function(np.asarray(x0, float), U, h)
        return GridResult(t=t, x=np.asarray(X, float).T, u=U.T, fv=np.asarray(fv, float).ravel())

    def simulate(self, x0: np.ndarray, excitation, t_final: float, *,
                 stop_at_liftoff: bool = True) -> Trajectory:
        """Like ``musclesim.integrate.simulate(model, x0, excitation, t_final, dt=t_final/N)``.

        With ``stop_at_liftoff`` the trajectory ends at the interpolated lift-off point (event
        ``"liftoff"``), as ``simulate`` does.
        """
        g = self.grid(x0, excitation, t_final)
        if not np.all(np.isfinite(g.x)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(g.x), axis=1))[0])
            if not stop_at_liftoff or (lo := g.liftoff()) is None or lo[0] > bad:
                from ..errors import IntegrationError

                raise IntegrationError(f"non-finite state at t = {g.t[bad]:.5f} s (step {bad}); "
                                       f"use more steps than {self.steps}")
        m = self.model
        events: dict[str, float] = {}
        t, x, u = g.t, g.x, g.u
        lo = g.liftoff() if stop_at_liftoff else None
        if lo is not None:
            k, s = lo
            h = t[1] - t[0]
            t_lo = t[k - 1] + s * h
            x_lo = x[k - 1] + s * (x[k] - x[k - 1])
            if callable(excitation):
                u_lo = np.asarray(excitation(t_lo), float).reshape(m.nu)
            else:
                u_lo = u[k - 1] + s * (u[k] - u[k - 1])
            t = np.append(t[:k], t_lo)
            x = np.vstack([x[:k], x_lo])
            u = np.vstack([u[:k], u_lo])
            events["liftoff"] = float(t_lo)
        return Trajectory(t, x, u, m.state_names, m.control_names, events=events)

    def __call__(self, x0: np.ndarray, U: np.ndarray, t_final: float) -> np.ndarray:
        """States (nx, N+1) for grid controls U (nu, N+1) over [0, t_final]."""
        X, _ = self.function(np.asarray(x0, float), np.asarray(U, float), t_final / self.steps)
        return np.asarray(X, float)

