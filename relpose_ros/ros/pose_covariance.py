"""The 6x6 covariance published with a pose: which estimate of relpose_ros.local.covariance applies."""
from __future__ import annotations

import numpy as np

from relpose_ros.local.covariance import UNOBSERVABLE_VARIANCE, relative_pose_covariance, rotation_only_covariance


def pose_covariance(res, f1, f2, weights=None) -> np.ndarray:
    """6x6 covariance for res from the bearings it was solved on (inlier subset if res.inliers).

    ambiguous: the pose is not determined (another physically valid pose fits as well): every
    variance UNOBSERVABLE_VARIANCE. pure_rotation (or no t): position block unobservable, rotation
    from the alignment residuals. A refined pose: the covariance of the geometric (Sampson) cost the
    refinement computed (res.covariance). Otherwise the Gauss-Newton estimate of the epipolar cost,
    the magnitude along t unobservable in both; that one describes the noise only, not the bias of
    the algebraic optimum at small baselines (docs/accuracy.md).
    """
    if res.status == "ambiguous":
        return UNOBSERVABLE_VARIANCE * np.eye(6)
    f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
    w = None if weights is None else np.asarray(weights, float)
    if res.inliers is not None and len(res.inliers) == len(f1):
        f1, f2 = f1[res.inliers], f2[res.inliers]
        w = None if w is None else w[res.inliers]
    if res.status == "pure_rotation" or res.t is None:
        return rotation_only_covariance(f1, f2, res.R, w)
    if res.covariance is not None:
        return np.asarray(res.covariance, float)
    return relative_pose_covariance(f1, f2, res.R, res.t, w)
