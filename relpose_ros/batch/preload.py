"""Imported by the local engine's forkserver: prepares that process (relpose_ros.process_setup) before it forks
the pool's workers."""
from relpose_ros.process_setup import prepare_process

prepare_process()
