"""Rising from a chair, the paper's second task (its Discussion): :mod:`.problem`."""

from .problem import CRITERIA, DURATION, SitToStand, build_problem

__all__ = ["CRITERIA", "DURATION", "SitToStand", "build_problem"]
