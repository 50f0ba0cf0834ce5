"""Shared by the A/B experiments: this checkout and a base commit side by side, each measured in its
own child process with PYTHONPATH pointing at its tree (public API only)."""
from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@contextlib.contextmanager
def base_and_this(commit: str):
    """{label: tree} for `commit` (a temporary git worktree, removed afterwards) and this checkout."""
    with tempfile.TemporaryDirectory() as tmp:
        base = os.path.join(tmp, "base")
        subprocess.run(["git", "-C", HERE, "worktree", "add", "-q", "--detach", base, commit], check=True)
        try:
            yield {"base " + commit: base, "this checkout": HERE}
        finally:
            subprocess.run(["git", "-C", HERE, "worktree", "remove", "--force", base], check=False)


def run_in_tree(tree: str, child: str, *args) -> dict:
    """Run `python -c child args...` with PYTHONPATH=tree; its last stdout line is JSON with the
    imported relpose_ros file under "file" (checked to lie in tree)."""
    env = {**os.environ, "PYTHONPATH": tree}
    res = subprocess.run([sys.executable, "-c", child, *map(str, args)], env=env, capture_output=True,
                         text=True, check=True, cwd=tree)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if not out["file"].startswith(tree):
        raise RuntimeError(f"{tree}: imported {out['file']}")
    return out
