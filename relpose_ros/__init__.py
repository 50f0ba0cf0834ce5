"""relpose_ros: certifiably globally optimal two-view relative pose (Briales et al., CVPR 2018) for ROS 2."""
import os

# All linear algebra here is on matrices of at most 40x40 (or thin N x 27 products): BLAS threads only
# add overhead, and on a loaded 2-core machine they made solves ~10x slower (measured, see README).
# Effective when relpose_ros is imported before numpy (console scripts); users may override it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
