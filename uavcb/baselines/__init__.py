"""Non-learning baselines (fixed policies): stay, the geometric formations (LAA, RAA) and the
mission calibration; the per-task optimisation references are :mod:`uavcb.optimise`."""
