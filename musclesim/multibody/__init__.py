"""A general multibody layer: spatial algebra and Featherstone's recursive algorithms on the
kinematic tree of a ``pin.Model``, evaluated on numpy numbers or casadi symbols alike.

It is a low layer: it imports numpy, casadi, pinocchio and :mod:`musclesim.errors` only.
:class:`Multibody` is the entry point; :mod:`.spatial` the 6-D algebra it is written in;
:class:`CoupledMultibody` (:mod:`.coupling`) the same tree with coordinates that are functions
(:class:`LinearFunction`, :class:`SimmSpline`, :class:`Constant`) of others, as OpenSim's
CustomJoints and coupler constraints make them.
"""

from .coupling import Constant, CoupledMultibody, Coupling, LinearFunction, SimmSpline
from .dynamics import SUPPORTED_JOINTS, Joint, Multibody, aba, crba, rnea
from .spatial import MX, NUMPY, SX, Backend, RigidInertia, backend_of

__all__ = ["MX", "NUMPY", "SUPPORTED_JOINTS", "SX", "Backend", "Constant", "CoupledMultibody",
           "Coupling", "Joint", "LinearFunction", "Multibody", "RigidInertia", "SimmSpline",
           "aba", "backend_of", "crba", "rnea"]
