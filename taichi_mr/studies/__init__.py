"""Convergence and work-precision studies."""
