"""Helpers shared by the sub-commands: one vocabulary of options, progress display, argument checks.

The shared options are added here so that every command spells them the same:
``--t-final`` / ``--dt``, ``--out`` / ``--overwrite``, ``--no-progress``.  Old
spellings stay as hidden aliases that warn (:func:`add_deprecated_alias`).
Default output directories follow one rule: ``<command>-results`` in the
current directory (``gallery-<name>-results`` for a gallery system).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = [
    "add_deprecated_alias",
    "add_output_options",
    "add_progress_option",
    "add_time_options",
    "api_to_cli",
    "bounded_int",
    "default_out",
    "finite_float",
    "nonzero_float",
    "phase",
    "positive_float",
    "progress_printer",
]


# --------------------------------------------------------------------- types
def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def finite_float(text: str) -> float:
    """argparse type: a finite float."""
    v = _number(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return v


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    v = _number(text)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return v


def nonzero_float(text: str) -> float:
    """argparse type: a finite float != 0."""
    v = finite_float(text)
    if v == 0:
        raise argparse.ArgumentTypeError("must be nonzero, got 0")
    return v


def bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {v}")
        return v

    parse.__name__ = "integer"
    return parse


# ------------------------------------------------------------ shared options
class _DeprecatedAlias(argparse.Action):
    """A hidden old spelling: stores into the new option's dest and warns once on stderr."""

    def __init__(self, option_strings, dest, *, new: str, **kwargs) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        sys.stderr.write(f"{parser.prog}: warning: {option_string} is deprecated; use {self.new}\n")
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser, old: str, new: str, *, dest: str, flag: bool = False, type: Callable | None = None
) -> None:  # noqa: A002
    """Accept ``old`` as a hidden, warning alias of option ``new`` (same ``dest``)."""
    kw: dict = {"nargs": 0, "const": True} if flag else {"type": type}
    parser.add_argument(old, dest=dest, action=_DeprecatedAlias, new=new, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kw)


def add_time_options(
    parser: argparse.ArgumentParser, *, t_final: float | None, dt: float | None, what: str = "RK4 time step"
) -> None:
    """``--t-final`` (alias ``--T``, deprecated) and ``--dt``, both positive and finite."""
    dflt = lambda v: f"(default: {v} s)" if v is not None else "(default: the entry's)"  # noqa: E731
    parser.add_argument("--t-final", type=positive_float, default=t_final, metavar="T", help=f"final time T in s {dflt(t_final)}")
    add_deprecated_alias(parser, "--T", "--t-final", dest="t_final", type=positive_float)
    parser.add_argument("--dt", type=positive_float, default=dt, help=f"{what} Δt in s {dflt(dt)}")


def add_progress_option(parser: argparse.ArgumentParser) -> None:
    """``--no-progress`` (alias ``--quiet``, deprecated)."""
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bars or phase messages on stderr (warnings and errors still appear)",
    )
    add_deprecated_alias(parser, "--quiet", "--no-progress", dest="no_progress", flag=True)


def _directory_name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("needs a directory name, e.g. --out results")
    if "\0" in text:
        raise argparse.ArgumentTypeError("a path cannot contain a NUL character")
    return text


def add_output_options(parser: argparse.ArgumentParser, *, default: str | None, required_note: str = "") -> None:
    """``--out DIR`` and ``--overwrite`` with the same meaning everywhere."""
    where = f"(default: {default})" if default else required_note
    parser.add_argument(
        "--out",
        default=default,
        metavar="DIR",
        type=_directory_name,
        help=f"output directory, created whole or not at all {where}".rstrip(),
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace DIR if an earlier ukdyn run wrote it (never a directory with other files)",
    )


def default_out(command: str, name: str | None = None) -> str:
    """The default output directory: ``<command>[-<name>]-results``."""
    return f"{command}-{name}-results" if name else f"{command}-results"


# ----------------------------------------------------------------- messages
_API_TO_CLI = {
    "check_initial=False": "--no-check-initial",
    "method='rk4'": "--method rk4",
    "method='Radau'": "--method Radau",
    "pass --overwrite (overwrite=True)": "pass --overwrite",
    "or pass on_inconsistent='warn' to accept the least-squares acceleration": (
        "or, in Python, pass on_inconsistent='warn' to accept the least-squares acceleration (no CLI flag)"
    ),
}


def api_to_cli(exc: BaseException) -> BaseException:
    """The same exception with Python keyword advice replaced by the CLI flag that does it."""
    text = str(exc)
    new = text
    for api, cli in _API_TO_CLI.items():
        new = new.replace(api, cli)
    if new == text:
        return exc
    try:
        out = type(exc)(new)
    except Exception:  # noqa: BLE001 - an exception class with another signature: keep the original
        return exc
    out.__cause__ = exc.__cause__
    return out


def phase(prog: str, text: str, *, enabled: bool = True) -> None:
    """Say on stderr what a phase that may take seconds is doing (silenced by ``--no-progress``)."""
    if not enabled:
        return
    sys.stderr.write(f"{prog}: {text}\n")
    sys.stderr.flush()


def progress_printer(label: str, *, enabled: bool = True, bar: bool | None = None) -> Callable[[int, int], None] | None:
    """A ``(done, total)`` callback showing progress on stderr.

    A bar redrawn in place when stderr is a terminal (and ``bar`` is not False);
    otherwise one line per ~10 % (logs, pipes, and runs that share the terminal).
    """
    if not enabled:
        return None
    tty = sys.stderr.isatty() if bar is None else bar and sys.stderr.isatty()
    state: dict[str, Any] = {"next": 0.1, "t0": None, "drawn": -1}

    def show(done: int, total: int) -> None:
        if state["t0"] is None:  # the clock starts with the work, not with the set-up before it
            state["t0"] = time.perf_counter()
        frac = min(done / total, 1.0) if total else 1.0
        if not tty:
            if frac >= state["next"] - 1e-12 or done >= total:
                sys.stderr.write(f"  {label}: {100 * frac:.0f}% ({done}/{total}, {time.perf_counter() - state['t0']:.1f} s)\n")
                sys.stderr.flush()
                while state["next"] <= frac + 1e-12:
                    state["next"] += 0.1
            return
        cells = int(30 * frac)
        if cells == state["drawn"] and done < total:
            return
        state["drawn"] = cells
        sys.stderr.write(f"\r  {label:<14s} [{'#' * cells:<30s}] {100 * frac:5.1f}%")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show
