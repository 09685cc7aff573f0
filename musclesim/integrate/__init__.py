"""The simulation layer, below ``musclesim.ocp``: fixed-step schemes (RK4, Heun, Euler,
Rosenbrock-W with the diagonal or the exact Jacobian), forward simulation with a Python loop or
a compiled step (:mod:`.simulate`, :mod:`.fastsim`) and the Radau reference (:mod:`.reference`).
"""
