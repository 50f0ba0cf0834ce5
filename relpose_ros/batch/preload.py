"""Imported by the local engine's forkserver: prepares that process (worker_setup) before it forks
the pool's workers."""
from relpose_ros.batch.worker_setup import prepare_process

prepare_process()
