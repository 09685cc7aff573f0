"""Cached evaluations of the shooting map and its derivatives, in scaled variables.

Every evaluation is keyed by the exact bytes of zhat, so the NLP's repeated requests (objective,
constraints, callback, final report at the same point) cost one integration, and a checkpoint
can replay a run (see :mod:`musclesim.ocp.checkpoint`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from musclesim.ocp.checkpoint import Checkpoint, zkey
from musclesim.ocp.differentiation import Adjoint
from musclesim.ocp.gradients import BatchRunner, FDResult, finite_difference, forward_steps
from musclesim.ocp.layout import ShootingLayout

log = logging.getLogger("musclesim.ocp")


@dataclass(frozen=True)
class Record:
    """One evaluation of J (Eq. 26) and c (Eqs. 27-28) in physical units."""

    J: float
    c: np.ndarray
    path_max: float
    ok: bool
    error: str | None

    def to_json(self) -> dict:
        return {"J": self.J, "c": self.c.tolist(), "path_max": self.path_max, "ok": self.ok,
                "error": self.error}

    @staticmethod
    def from_json(d: dict) -> Record:
        return Record(J=float(d["J"]), c=np.asarray(d["c"], float), path_max=float(d["path_max"]),
                      ok=bool(d["ok"]), error=d["error"])


class Evaluator:
    """Point values and gradients at scaled parameters zhat (z = D * zhat)."""

    def __init__(self, tr: ShootingLayout, shooting, runner: BatchRunner, D: np.ndarray,
                 checkpoint: Checkpoint | None = None) -> None:
        self.tr, self.shooting, self.runner, self.D = tr, shooting, runner, np.asarray(D, float)
        self.lb_hat = tr.lb / self.D
        self.ub_hat = tr.ub / self.D
        self.checkpoint = checkpoint
        self._points: dict[str, Record] = {}
        self._grads: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if checkpoint is not None:
            self._points = {k: Record.from_json(v) for k, v in checkpoint.evaluations.items()}
            self._grads = {k: (np.asarray(v["gJ"], float), np.asarray(v["Jc"], float))
                           for k, v in checkpoint.gradients.items()}
        self.nfev = 0  # distinct points evaluated for the NLP (replayed ones included)
        self.ngev = 0  # distinct gradients (replayed ones included)
        self.integrations = 0  # forward integrations actually run here (incl. FD perturbations)
        self.replayed = 0  # points and gradients served from a resumed checkpoint
        self._seen: set[str] = set()
        self._seen_grad: set[str] = set()

    def z(self, zhat: np.ndarray) -> np.ndarray:
        return np.asarray(zhat, float) * self.D

    def _store(self, key: str, rec: Record) -> None:
        self._points[key] = rec
        if self.checkpoint is not None:
            self.checkpoint.add_evaluation(key, rec.to_json())

    def point(self, zhat: np.ndarray) -> Record:
        """J, c and path maximum at zhat (one cached forward integration)."""
        zhat = np.asarray(zhat, float)
        key = zkey(zhat)
        if key not in self._seen:
            self._seen.add(key)
            self.nfev += 1
            if key in self._points:
                self.replayed += 1
        if key in self._points:
            return self._points[key]
        self.integrations += 1
        ev = self.runner(self.z(zhat)[None, :])
        rec = Record(J=float(ev.J[0]), c=ev.c[0].copy(), path_max=float(ev.path_max[0]),
                     ok=bool(ev.ok[0]), error=ev.errors[0] if ev.errors else None)
        self._store(key, rec)
        return rec

    def _values(self, Zhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ev = self.runner(Zhat * self.D[None, :])
        self.integrations += Zhat.shape[0]
        F = np.concatenate([ev.J[:, None], ev.c], axis=1)
        return F, ev.ok.copy()

    def _lane_gradient(self, zhat: np.ndarray, grad) -> FDResult | None:
        """Forward differences on SIMD lanes (the step rule of :func:`finite_difference`, in
        scaled variables); None when the lanes miss the base event (serial differences then)."""
        h, sign = forward_steps(zhat, self.ub_hat, grad.step)
        z = self.z(zhat)
        hz = (z + sign * h * self.D) - z  # exactly representable in z
        out = self.shooting.lane_differences(z, hz, grad.lanes)
        self.integrations += zhat.size + 1
        if out is None:
            log.warning("lane differences: the lanes do not see the base event (it grazes "
                        "zero, or lies on the last grid point); serial differences here")
            return None
        gJ, Jc = out
        failed = [int(i) for i in np.flatnonzero(~np.isfinite(gJ))]
        return FDResult(gJ=np.nan_to_num(gJ) * self.D, Jc=np.nan_to_num(Jc) * self.D[None, :],
                        evaluations=zhat.size, failed_columns=failed)

    def gradient(self, zhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dJ/dzhat (nz,) and dc/dzhat (nc, nz) at zhat (Fig. 1 step 4)."""
        zhat = np.asarray(zhat, float)
        key = zkey(zhat)
        base = self.point(zhat)
        if key not in self._seen_grad:
            self._seen_grad.add(key)
            self.ngev += 1
            if key in self._grads:
                self.replayed += 1
        if key in self._grads:
            return self._grads[key]
        grad = self.tr.method.gradient
        if isinstance(grad, Adjoint):
            _, _, gJ, Jc = self.shooting.exact(self.z(zhat))
            gJ = gJ * self.D
            Jc = Jc * self.D[None, :]
            self.integrations += 1
        else:
            f0 = np.concatenate([[base.J], base.c])
            lanes = getattr(grad, "lanes", None)
            res = None
            if lanes:
                res = self._lane_gradient(zhat, grad)
            if res is None:
                res = finite_difference(self._values, zhat, f0, self.lb_hat, self.ub_hat,
                                        kind=grad.name, rel_step=grad.step)
            if res.failed_columns:
                log.warning("finite differences: perturbed integrations failed for variables %s;"
                            " their derivatives are set to 0", res.failed_columns)
            gJ, Jc = res.gJ, res.Jc
        self._grads[key] = (gJ, Jc)
        if self.checkpoint is not None:
            self.checkpoint.add_gradient(key, {"gJ": gJ.tolist(), "Jc": Jc.tolist()})
        return gJ, Jc
