"""Particle lattices (levels) and their sparse support."""
