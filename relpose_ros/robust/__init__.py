"""Robust estimation on top of the certified solver: LO-MSAC (ransac.py), GNC-TLS (gnc.py), the
rotation-only competitor (rotation_model.py), minimal solvers (five_point.py)."""
