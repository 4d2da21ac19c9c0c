"""Helpers shared by the sub-commands: progress display and argument checks."""

from __future__ import annotations

import sys
from typing import Callable


def progress_printer(label: str, *, enabled: bool = True) -> Callable[[int, int], None] | None:
    """A ``(done, total)`` callback drawing a one-line progress bar on stderr."""
    if not enabled:
        return None
    tty = sys.stderr.isatty()

    def show(done: int, total: int) -> None:
        frac = done / total if total else 1.0
        if not tty:  # logs: one line per quarter
            if done in (total // 4, total // 2, 3 * total // 4, total):
                sys.stderr.write(f"  {label}: {100 * frac:.0f}%\n")
            return
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r  {label:<14s} [{bar:<30s}] {100 * frac:5.1f}%")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    import argparse
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return v
