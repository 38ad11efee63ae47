"""Registered interpolation and diffusion kernels."""
