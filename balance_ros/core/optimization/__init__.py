"""
Offline optimisation: rollouts with gradients, equilibria, LQR, gain optimisation.

Benchmarks.
"""
