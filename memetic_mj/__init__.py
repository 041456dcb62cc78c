"""memetic-mj: memetic learning, genetic algorithms and eligibility-trace RL on a physics-based
truck-and-trailer backing task (after Hougen et al., "Memetic learning: a novel learning method
for multi-robot systems")."""

__version__ = "0.1.0"
