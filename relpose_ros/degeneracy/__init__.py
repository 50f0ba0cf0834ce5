"""Degenerate configurations: pure rotation, planar scenes and other ambiguities."""
