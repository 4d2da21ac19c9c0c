"""Command-line interface: argument parsing -> public API. Holds no logic.

Each sub-command lives in ``ukdyn.commands.<name>`` and provides
``add_arguments(parser)`` and ``run(args) -> int``.

Every failure is one line on stderr and a non-zero exit status: 2 for a
usage or domain error, 1 for an unexpected error, 130 after SIGINT (Ctrl-C),
143 after SIGTERM.  ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import importlib
import signal
import sys
import threading
import warnings
from typing import Iterator, Sequence

from .errors import UkdynError

__all__ = ["main"]

COMMANDS: dict[str, tuple[str, str]] = {
    "paper": ("ukdyn.commands.paper", "reproduce the paper's figures 2-7 and tables 4-5"),
    "simulate": ("ukdyn.commands.simulate", "run one tracking simulation with your own settings"),
    "closed-forms": ("ukdyn.commands.closed_forms", "print the derived closed forms of the unicycle law"),
    "gallery": ("ukdyn.commands.gallery", "run a system of the gallery and write figures and an animation"),
    "robustness": ("ukdyn.commands.robustness", "Monte-Carlo robustness study: paper law vs feedback"),
    "sweep": ("ukdyn.commands.sweep", "run a scenario file: Monte-Carlo / parameter sweep, Dask, resumable"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors that point at this (sub-)command's help, and no prefix abbreviation."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)  # `--t 3` must not become `--trajectory 3`
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that every ``finally`` and cleanup runs."""


def _on_sigterm(signum, frame) -> None:  # noqa: ARG001 - signal handler signature
    raise _Terminated()


@contextlib.contextmanager
def _sigterm_as_exception() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _say(line: str) -> None:
    """One line on stderr; on a terminal it first clears a progress bar left half-drawn."""
    try:
        lead = "\r\x1b[K" if sys.stderr.isatty() else ""
        sys.stderr.write(f"{lead}{line}\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def _one_line(text: object) -> str:
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


@contextlib.contextmanager
def _one_line_warnings(prog: str) -> Iterator[None]:
    """Show every warning as ``prog: warning: message`` on one line."""
    old = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ARG001
        try:
            (file or sys.stderr).write(f"{prog}: warning: {_one_line(message)}\n")
        except (OSError, ValueError):
            pass

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = old


def _build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    from . import __version__

    parser = _Parser(prog="ukdyn", description="Udwadia–Kalaba + UEP dynamics and control")
    parser.add_argument("--version", action="version", version=f"ukdyn {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    subs: dict[str, argparse.ArgumentParser] = {}
    for name, (module, help_text) in COMMANDS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue  # sub-command not installed in this build
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.add_arguments(p)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show the full traceback of an error")
        p.set_defaults(_run=mod.run)
        subs[name] = p
    return parser, subs


def _unrecognized(p: argparse.ArgumentParser, extra: list[str]) -> None:
    """Fail with the sub-command's own usage line, suggesting the nearest option."""
    msg = f"unrecognized arguments: {' '.join(extra)}"
    first = next((a for a in extra if a.startswith("--")), None)
    if first:
        known = [o for a in p._actions if a.help != argparse.SUPPRESS for o in a.option_strings]
        near = difflib.get_close_matches(first.split("=", 1)[0], known, n=1, cutoff=0.7)
        if near:
            msg += f"; did you mean {near[0]}?"
    p.error(msg)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ukdyn`` command."""
    from .io import output_command

    if argv is None and "matplotlib" not in sys.modules:
        # the command line only writes files: Agg unless the user chose a backend (library code never
        # chooses one); set before matplotlib is imported, and only for the real command line
        import os

        os.environ.setdefault("MPLBACKEND", "Agg")
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    prog = "ukdyn"
    token = output_command.set(" ".join(["ukdyn", *argv]))
    try:
        with _sigterm_as_exception(), _one_line_warnings(prog):
            try:
                parser, subs = _build_parser()
                args, extra = parser.parse_known_args(argv)
                command = getattr(args, "command", None)
                if extra:
                    _unrecognized(subs.get(command, parser) if command is not None else parser, extra)
                if not getattr(args, "_run", None):
                    parser.print_help()
                    return 2
                debug = bool(getattr(args, "debug", False))
                prog = f"ukdyn {command}"
                with _one_line_warnings(prog):
                    return int(args._run(args) or 0)
            except BrokenPipeError:  # e.g. `ukdyn closed-forms | head`: not an error
                import os

                with contextlib.suppress(OSError):
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 0
            except (UkdynError, ValueError, OSError) as exc:
                if debug:
                    raise
                _say(f"{prog}: error: {_one_line(exc)}")
                return 2
            except KeyboardInterrupt:
                _say(f"{prog}: interrupted (SIGINT); no partial output was left")
                return 130
            except _Terminated:
                _say(f"{prog}: terminated (SIGTERM); no partial output was left")
                return 143
            except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, not a traceback
                if debug:
                    raise
                _say(
                    f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)} "
                    "(run with --debug for the traceback and please report it)"
                )
                return 1
    finally:
        output_command.reset(token)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
