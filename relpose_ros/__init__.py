"""relpose_ros: certifiably globally optimal two-view relative pose (Briales et al., CVPR 2018) for ROS 2.

Solve with relpose_ros.core.solve_relative_pose; everything else is layered under it (see README).
"""
__version__ = "0.1.0"


def single_threaded_blas():
    """Limit BLAS/OpenMP pools to one thread for this process (threadpoolctl), whatever was imported
    first: every matrix here is at most 40x40, where threads only add overhead (docs/bench_sdp.md).
    Called by the solver process, the node, the CLI tools and the benchmarks; returns the limiter
    (call .restore_original_limits() to undo)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)
