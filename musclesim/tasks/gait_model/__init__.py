"""A real OpenSim model standing and squatting: gait10dof18musc (assets/opensim_models/) on
four contact spheres, its static equilibrium, forward simulations from it, and a minimum-effort
squat solved by direct collocation (``examples/gait_model.py``)."""
