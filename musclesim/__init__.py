"""musclesim: predictive simulation and optimal control of musculoskeletal systems."""
