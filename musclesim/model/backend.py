"""Array namespaces so one formula serves numpy arrays and casadi symbols.

The muscle physics (curves, Eq. 30, Eqs. 31-32, heel spring) is written once against this
small namespace: ``NP`` evaluates it on numpy arrays (the reference model), ``CA`` builds casadi
expressions of the same formula (the symbolic twin used for exact derivatives and compiled
shooting). Only element-wise operations are offered.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

NP = SimpleNamespace(
    name="numpy",
    exp=np.exp,
    log=np.log,
    sqrt=np.sqrt,
    sinh=np.sinh,
    asinh=np.arcsinh,
    maximum=np.maximum,
    minimum=np.minimum,
    where=np.where,
    abs=np.abs,
)


def _casadi_namespace() -> SimpleNamespace:
    import casadi as ca

    return SimpleNamespace(
        name="casadi",
        exp=ca.exp,
        log=ca.log,
        sqrt=ca.sqrt,
        sinh=ca.sinh,
        asinh=ca.asinh,
        maximum=ca.fmax,
        minimum=ca.fmin,
        where=lambda c, a, b: ca.if_else(c, a, b),
        abs=ca.fabs,
    )


class _Lazy:
    """casadi is imported only when the symbolic twin is first used."""

    _ns: SimpleNamespace | None = None

    def __getattr__(self, item: str):
        if _Lazy._ns is None:
            _Lazy._ns = _casadi_namespace()
        return getattr(_Lazy._ns, item)


CA = _Lazy()
