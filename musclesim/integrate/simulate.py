"""Forward simulation of a model: fixed-step Rosenbrock-W (default) or RK4, with a lift-off event.

The default scheme is the two-stage Rosenbrock-W method of :mod:`musclesim.integrate.rosenbrock`,
semi-implicit on the stiff tendon-force states (Eq. 30), evaluated on the model's compiled
casadi twin; explicit RK4 on the Pinocchio model stays available (``scheme="rk4"``) but needs
steps ≲ 0.2 ms near standing and fails when a tendon goes slack at low activation.

Fixed steps (not adaptive) so that the map controls → outcome is smooth, as finite-difference
gradients need (DESIGN.md). Lift-off (vertical ground force F_v reaching 0, Eq. 35) is located by
linear interpolation of F_v inside the step where it changes sign, and the state there by the
same interpolation; no step-size-dependent event logic.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from ..errors import IntegrationError
from ..trajectory import Trajectory

log = logging.getLogger("musclesim.integrate.simulate")


def _as_excitation(excitation, nu: int) -> Callable[[float], np.ndarray]:
    if callable(excitation):
        return excitation
    u = np.broadcast_to(np.asarray(excitation, float), (nu,)).copy()
    return lambda t: u


def _stepper(model, scheme: str, rhs: Callable | None, uf: Callable):
    """(step(t, x, h) -> x after one step, F_v(x) in N) of a scheme: the compiled Rosenbrock-W
    step of the casadi twin (:mod:`.rosenbrock`), or classical RK4 (:class:`.schemes.RK4`) on
    the Pinocchio model or ``rhs``."""
    if scheme == "rosenbrock":
        ros, grf = model.symbolic.rosenbrock_step, model.symbolic.grf

        def ros_step(t, x, h):
            return np.asarray(ros(x, uf(t), uf(t + h), h)).ravel()

        return ros_step, lambda x: float(grf(x)[1])
    from .schemes import RK4, numpy_namespace

    f, rk4, xp = (model.rhs if rhs is None else rhs), RK4(), numpy_namespace()

    def rk4_step(t, x, h):
        return rk4.step(f, t, x, [uf(t), uf(t + h / 2), uf(t + h)], h, xp)

    return rk4_step, lambda x: model.ground_reaction(x)[1]


def simulate(model, x0: np.ndarray, excitation, t_final: float, *, dt: float | None = None,
             scheme: str = "rosenbrock", stop_at_liftoff: bool = True,
             rhs: Callable | None = None, record_every: int = 1) -> Trajectory:
    """Integrate ẋ = f(x, u(t)) from x0 with a fixed-step scheme.

    Parameters
    ----------
    model : Model
    x0 : initial state (e.g. ``model.standing_state()``)
    excitation : callable t -> u (n_muscles,), or a constant array/scalar
    t_final : end time, s
    dt : step, s; default 0.5 ms (Rosenbrock-W) or 0.2 ms (RK4). RK4 needs dt ≲ 0.2 ms for the
        tendon states at low activation (assets/README.md §6); the benchmark prints the
        largest stable step of each scheme.
    scheme : "rosenbrock" (semi-implicit, compiled twin) or "rk4" (explicit, Pinocchio model
        or ``rhs``)
    stop_at_liftoff : stop where F_v crosses zero after having been positive (Eq. 35)
    rhs : alternative f(t, x, u) with the model's layout (e.g. ``model.symbolic.rhs_numpy``)
    record_every : keep every k-th step in the returned trajectory

    Tendon forces that a step takes below 0 are set to 0 (slack tendon held at 0, §4); the
    number of such steps is logged at INFO level.
    """
    if scheme not in ("rosenbrock", "rk4"):
        raise ValueError(f"scheme must be 'rosenbrock' or 'rk4', got '{scheme}'")
    dt = (5e-4 if scheme == "rosenbrock" else 2e-4) if dt is None else dt
    uf = _as_excitation(excitation, model.nu)
    step, fv_of = _stepper(model, scheme, rhs, uf)
    n = int(np.ceil(t_final / dt - 1e-9))
    h = t_final / n
    x = np.array(x0, float)
    ts, xs, us = [0.0], [x.copy()], [np.asarray(uf(0.0), float)]
    fv_prev = fv_of(x)
    t = 0.0
    events: dict[str, float] = {}
    f_slice = model.slices["tendon_force"]
    n_clamped = 0
    for k in range(n):
        x_new = step(t, x, h)
        # Slack tendon, discrete time: Eq. 30 holds F_T at 0 (dF_T/dt = max(rate, 0) at
        # F_T <= 0, assets/README.md §4), but a finite step can overshoot below 0. Hold it at 0.
        neg = x_new[f_slice] < 0.0
        if np.any(neg):
            x_new[f_slice] = np.where(neg, 0.0, x_new[f_slice])
            n_clamped += 1
        if not np.all(np.isfinite(x_new)):
            raise IntegrationError(f"non-finite state at t = {t + h:.5f} s (step {k + 1}); "
                                   f"try a smaller dt than {h:g} s")
        fv = fv_of(x_new) if stop_at_liftoff else 1.0
        if stop_at_liftoff and fv_prev > 0 >= fv:
            s = fv_prev / (fv_prev - fv)
            t_lo = t + s * h
            x_lo = x + s * (x_new - x)
            ts.append(t_lo)
            xs.append(x_lo)
            us.append(np.asarray(uf(t_lo), float))
            events["liftoff"] = t_lo
            break
        fv_prev = fv
        x, t = x_new, t + h
        if (k + 1) % record_every == 0 or k == n - 1:
            ts.append(t)
            xs.append(x.copy())
            us.append(np.asarray(uf(t), float))
    if n_clamped:
        log.info("tendon force held at 0 (slack) after %d of %d steps", n_clamped, k + 1)
    return Trajectory(np.array(ts), np.array(xs), np.array(us), model.state_names,
                      model.control_names, events=events)
