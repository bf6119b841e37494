"""The comparison study (auv-compare): cases, claims, Monte Carlo, the co-simulation and the
batched runs."""
