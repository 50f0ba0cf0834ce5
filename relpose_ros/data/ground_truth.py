"""Ground-truth poses at image stamps (no ROS): interpolation of a pose table, relative poses.

Rows (t, tx, ty, tz, qx, qy, qz, qw): pose of the tracked body in the world at time t (seconds).
interpolate_poses() gives 4x4 body-to-world at given stamps (SLERP + linear), near_ground_truth()
the stamps it is meaningful for, relative_pose() T_ij = inv(T_wi) @ T_wj (camera j in camera i).
PoseTrack does both on integer nanosecond stamps, in seconds from its first pose (absolute epoch
seconds as floats resolve only ~0.2 us), so every reader of the same poses gets the same numbers.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def near_ground_truth(stamps, gt_stamps, max_gap_s: float) -> np.ndarray:
    """Mask of stamps inside the ground-truth span and within max_gap_s of a ground-truth row."""
    stamps = np.asarray(stamps, float)
    order = np.sort(np.asarray(gt_stamps, float))
    if len(order) < 2:
        return np.zeros(len(stamps), bool)
    idx = np.clip(np.searchsorted(order, stamps), 1, len(order) - 1)
    gap = np.minimum(np.abs(stamps - order[idx - 1]), np.abs(order[idx] - stamps))
    return (stamps >= order[0]) & (stamps <= order[-1]) & (gap <= max_gap_s)


def interpolate_poses(gt: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Body-to-world 4x4 at stamps from rows (t, tx, ty, tz, qx, qy, qz, qw): SLERP + linear."""
    gt = gt[np.argsort(gt[:, 0])]
    _, uniq = np.unique(gt[:, 0], return_index=True)
    gt = gt[uniq]
    rot = Slerp(gt[:, 0], Rotation.from_quat(gt[:, 4:8]))(stamps)
    T = np.tile(np.eye(4), (len(stamps), 1, 1))
    T[:, :3, :3] = rot.as_matrix()
    T[:, :3, 3] = np.stack([np.interp(stamps, gt[:, 0], gt[:, c]) for c in (1, 2, 3)], axis=1)
    return T


def relative_pose(T_wi: np.ndarray, T_wj: np.ndarray) -> np.ndarray:
    """T_ij = inv(T_wi) @ T_wj: frame j in frame i (4x4, metric)."""
    return np.linalg.inv(T_wi) @ T_wj


class PoseTrack:
    """Poses (M, 7) = tx ty tz qx qy qz qw at integer stamps_ns (M,): interpolation and coverage."""

    def __init__(self, stamps_ns, poses, max_gap_s: float):
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        self.t0 = int(stamps_ns.min())
        self.rows = np.column_stack([self._sec(stamps_ns), np.asarray(poses, float)])
        self.max_gap = float(max_gap_s)

    def _sec(self, stamps_ns) -> np.ndarray:
        return (np.asarray(stamps_ns, dtype=np.int64) - self.t0) / 1e9

    def covers(self, stamps_ns) -> np.ndarray:
        """Mask of stamps within max_gap_s of a pose, inside the track's span."""
        return near_ground_truth(self._sec(np.atleast_1d(stamps_ns)), self.rows[:, 0], self.max_gap)

    def at(self, stamps_ns) -> np.ndarray:
        """(K, 4, 4) body-to-world at the stamps."""
        return interpolate_poses(self.rows, self._sec(np.atleast_1d(stamps_ns)))
