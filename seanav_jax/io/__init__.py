"""Checkpoints and metrics on disk."""
