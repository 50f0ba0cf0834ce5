"""Once per solver process: one BLAS thread, and the solver's compiled kernels loaded by one robust
solve of a small synthetic pair (numba loads each kernel from its on-disk cache on its first call).

Used by the node's solver child (ros/solver_process) before it says "ready", and by the batch: the
local engine's forkserver runs `prepare_process` once (module `relpose_ros.batch.preload`), so every
worker forked from it starts with both done; a Ray worker does it in its first task.
"""
from __future__ import annotations

from relpose_ros import single_threaded_blas

_prepared = False


def prepare_process() -> None:
    """Idempotent per process."""
    global _prepared
    if _prepared:
        return
    single_threaded_blas()
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - only a head start: the first real solve loads what it did not
        pass
    _prepared = True


def _warm_up() -> None:
    from relpose_ros.core import solve_relative_pose
    from relpose_ros.data.synthetic import FOCAL_PX, make_instance

    inst = make_instance(0, num_points=60, outlier_ratio=0.2, translation=1.0)
    solve_relative_pose(inst.f1, inst.f2, method="auto", robust="ransac", focal_px=FOCAL_PX)
