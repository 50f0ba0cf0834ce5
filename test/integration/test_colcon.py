"""colcon build (colcon-core + colcon-ros from pip) of the package in a temp workspace.

Checks the layout `ros2 run relpose_ros relpose_node` relies on, then starts the installed executable
(with the installed Python package first on PYTHONPATH) and stops it with SIGINT.
"""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
TIMEOUT = 120.0
START_TIMEOUT = 600.0  # the installed copy compiles its kernels on its first start (minutes on a slow machine)
_SOURCES = ("setup.py", "setup.cfg", "package.xml", "resource", "config", "relpose_ros", "msg_adapters")


def _copy_package(dst: Path) -> None:
    dst.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in _SOURCES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=ignore)
        else:
            shutil.copy2(src, dst / name)


def _wait_for(path: Path, text: str, proc, timeout=TIMEOUT) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if text in path.read_text():
            return True
        time.sleep(0.1)
    return text in path.read_text()


def test_colcon_build_installs_executable_and_it_starts(tmp_path):
    ws = tmp_path / "ws"
    _copy_package(ws / "src" / "relpose_ros")
    env = {**os.environ, "PATH": f"{BIN}:{os.environ.get('PATH', '')}"}
    build = subprocess.run([str(BIN / "colcon"), "build", "--base-paths", "src"], cwd=ws, env=env,
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = ws / "install" / "relpose_ros"
    exe = prefix / "lib" / "relpose_ros" / "relpose_node"
    assert exe.is_file() and os.access(exe, os.X_OK)
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "relpose_ros").is_file()
    assert (prefix / "share" / "relpose_ros" / "package.xml").is_file()
    assert (prefix / "share" / "relpose_ros" / "config" / "relpose.yaml").is_file()

    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    run_env = {**env, "PYTHONPATH": f"{site}:{env.get('PYTHONPATH', '')}", "ROS_DOMAIN_ID": "30",
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "AMENT_PREFIX_PATH": str(prefix),
               "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
    where = subprocess.run([sys.executable, "-c", "import relpose_ros.ros.node as n; print(n.__file__)"],
                           env=run_env, cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
    assert where.stdout.strip().startswith(str(site)), where.stdout + where.stderr

    log = tmp_path / "node.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([str(exe), "--ros-args", "--params-file",
                                 str(prefix / "share" / "relpose_ros" / "config" / "relpose.yaml")],
                                env=run_env, cwd=tmp_path, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        assert _wait_for(log, "ready", proc, START_TIMEOUT), log.read_text()
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert rc == 0 and "Traceback" not in text, text
