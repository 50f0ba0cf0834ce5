"""Geometry of two calibrated views: SO(3), essential matrices, cheirality, residuals, the
canonical frame of the essential form's symmetry."""
