"""Outputs of a run: field and particle exports, checkpoints, the run folder."""
