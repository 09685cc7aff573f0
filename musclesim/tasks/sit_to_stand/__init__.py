"""Rising from a chair, the paper's second task (its Discussion): :mod:`.problem`."""

from .problem import CRITERIA, DURATION, build_problem

__all__ = ["CRITERIA", "DURATION", "build_problem"]
