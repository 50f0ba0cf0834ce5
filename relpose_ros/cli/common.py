"""Shared CLI plumbing: bad input -> one line on stderr and a nonzero exit, never a traceback."""
from __future__ import annotations

import argparse
import math
import os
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


def finite_float(lo: float = -math.inf, *, strict: bool = False):
    """argparse type: a finite float >= lo (> lo when strict); NaN and inf are refused."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(x) or x < lo or (strict and x == lo):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number {'>' if strict else '>='} {lo:g}")
        return x
    return parse


def int_at_least(lo: int):
    """argparse type: an integer >= lo."""
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if x < lo:
            raise argparse.ArgumentTypeError(f"{text!r}: must be >= {lo}")
        return x
    return parse


def refuse_existing(paths, force: bool) -> None:
    """CliError when an output file exists and force is not set (checked before any work)."""
    for p in paths:
        if p and os.path.lexists(p) and not force:
            raise CliError(f"{p} exists already, not overwriting (use --force)")
