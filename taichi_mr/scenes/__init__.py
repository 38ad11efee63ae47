"""Scenes: the schema of scene files, their loading, and the vortex kinds."""
