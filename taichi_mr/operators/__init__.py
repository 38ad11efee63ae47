"""Operators on levels: particle-mesh transfer and diffusion."""
