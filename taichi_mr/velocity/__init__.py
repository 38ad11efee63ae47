"""Velocity from vorticity: FFT solvers on a lattice box and direct sums."""
