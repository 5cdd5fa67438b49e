"""Applications: the rsr CLI and its commands, experiments, benchmarks, the closed loop, plots."""
