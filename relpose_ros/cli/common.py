"""Shared CLI plumbing: bad input -> one line on stderr and a nonzero exit, never a traceback."""
from __future__ import annotations

import sys

from relpose_ros import single_threaded_blas

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


class CliError(Exception):
    """A user-facing error; str(exc) is the one-line message."""


def run(prog: str, fn, argv=None, expected=(CliError, ValueError, OSError)) -> int:
    """Call fn(argv) -> exit code (BLAS single-threaded); map expected errors to exit 2, anything
    else to exit 3."""
    single_threaded_blas()
    try:
        return int(fn(argv) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except expected as exc:
        print(f"{prog}: error: {_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - promise: never a traceback
        print(f"{prog}: internal error: {type(exc).__name__}: {_line(exc)}", file=sys.stderr)
        return EXIT_INTERNAL


def _line(exc) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.strerror}: {exc.filename}" if exc.filename else exc.strerror
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
