"""Studies over many runs: Monte Carlo and sweeps (in-process), the paper's
reproduction, episode metrics and figures."""
