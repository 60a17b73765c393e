"""Studies built on simulations: the paper's reproduction, law comparisons, sweeps, gain tuning
and benchmarks."""
