"""Writing results: CSV/JSON tables and output directories that appear whole or not at all.

An output directory written by ukdyn carries a marker file, ``.ukdyn-output``
(JSON: writer, version, command, time, and the list of files written).  Only a
directory with that marker and no other files may be replaced (``overwrite``);
the current directory, its ancestors, the home directory and ``/`` never are.

The replacement is a swap of renames that leaves either the old or the new
output in place whenever the process dies: the new output is written into a
temporary sibling ``.NAME.tmp-PID-START-XXXX``; the old directory is renamed to
``.NAME.old-PID-START-XXXX``, the new one to ``NAME``, and the backup is deleted.
A later run into the same parent finds what a killed run left behind (by name,
by marker, and by its owner process being gone) and restores the backup of a
missing output or deletes the leftovers (:func:`recover_interrupted`).
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import datetime
import json
import os
import re
import secrets
import shutil
import signal
import socket
import tempfile
import warnings
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from .errors import OutputExistsError, OutputPathError

__all__ = [
    "MARKER",
    "atomic_output_dir",
    "check_output_dir",
    "output_command",
    "recover_interrupted",
    "write_csv",
    "write_json",
    "write_rows_csv",
]

MARKER = ".ukdyn-output"
"""Name of the marker file in every output directory ukdyn writes."""

output_command: contextvars.ContextVar[str | None] = contextvars.ContextVar("ukdyn_output_command", default=None)
"""The command recorded in the marker (the CLI sets it; ``None`` = the Python API)."""

_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<pid>\d+)-(?P<start>\d+)-[A-Za-z0-9_]+$")
_MAX_MARKER_BYTES = 1 << 20


# ------------------------------------------------------------------ processes
def _process_start(pid: int) -> int:
    """Start time of process ``pid`` in clock ticks since boot (Linux), 0 when unknown."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read().decode("ascii", "replace")
        return int(stat[stat.rindex(")") + 2 :].split()[19])
    except (OSError, ValueError, IndexError):
        return 0


def _owner_alive(pid: int, start: int) -> bool:
    """True while the process that created a leftover may still be using it."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's live process
    except OverflowError:
        return False
    if start:
        now = _process_start(pid)
        if now and now != start:
            return False  # the pid was reused by another process
    return True


def _tag() -> str:
    pid = os.getpid()
    return f"{pid}-{_process_start(pid)}-"


# -------------------------------------------------------------------- markers
def _read_marker(d: Path) -> dict | None:
    """The marker of directory ``d`` if it is a valid ukdyn marker, else None."""
    m = d / MARKER
    try:
        if m.is_symlink() or not m.is_file() or m.stat().st_size > _MAX_MARKER_BYTES:
            return None
        data = json.loads(m.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or data.get("writer") != "ukdyn":
        return None
    return data


def _tree(d: Path) -> list[str]:
    """Every path below ``d`` (files and directories, symlinks not followed), relative, sorted."""
    found = []
    for root, dirs, files in os.walk(d):
        rel = Path(root).relative_to(d)
        for n in (*dirs, *files):
            found.append((rel / n).as_posix())
    return sorted(p for p in found if p != MARKER)


def _foreign(d: Path) -> list[str]:
    """Paths below ``d`` that its marker does not list (all of them without a complete marker)."""
    marker = _read_marker(d) or {}
    listed = marker.get("files") if marker.get("state") == "complete" else None
    return sorted(set(_tree(d)) - set(listed if isinstance(listed, list) else []))


def _write_marker(d: Path, **fields: object) -> None:
    from . import __version__

    data = {
        "writer": "ukdyn",
        "version": __version__,
        "command": output_command.get() or "python API",
        "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "pid": os.getpid(),
        "host": socket.gethostname(),
        **fields,
    }
    part = d / (MARKER + ".part")
    with open(part, "x", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1)
        fh.write("\n")
    os.replace(part, d / MARKER)


# ------------------------------------------------------------------- recovery
def recover_interrupted(parent: str | os.PathLike[str]) -> list[str]:
    """Undo or finish what killed ukdyn runs left in directory ``parent``.

    Only hidden ``.NAME.tmp-*`` / ``.NAME.old-*`` directories that carry a ukdyn
    marker (or are empty), belong to this user and whose creating process (on
    this host) is gone are touched: a backup whose output ``NAME`` is missing is renamed back
    to ``NAME`` (the old output is restored); every other leftover is deleted.

    Returns
    -------
    list of str
        One line per action taken (also issued as a ``RuntimeWarning``).
    """
    parent = Path(parent)
    done: list[str] = []
    try:
        entries = sorted(os.scandir(parent), key=lambda e: e.name)
    except OSError:
        return done
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    for e in entries:
        m = _LEFTOVER.match(e.name)
        if not m or not e.is_dir(follow_symlinks=False):
            continue
        try:
            if uid is not None and e.stat(follow_symlinks=False).st_uid != uid:
                continue
        except OSError:
            continue
        if _owner_alive(int(m["pid"]), int(m["start"])):
            continue
        path = Path(e.path)
        marker = _read_marker(path)
        if marker is not None and m["kind"] == "tmp" and marker.get("host", socket.gethostname()) != socket.gethostname():
            continue  # written from another machine (a shared file system): its pid means nothing here
        if marker is None:
            with contextlib.suppress(OSError):
                path.rmdir()  # an empty leftover (killed before its marker was written)
                done.append(f"removed the empty leftover {path}")
            continue
        target = parent / m["name"]
        try:
            if m["kind"] == "old" and not os.path.lexists(target):
                os.rename(path, target)
                done.append(f"restored {target} from the backup an interrupted run left ({e.name})")
            elif m["kind"] == "old" and _foreign(path):
                done.append(f"left {path} in place: it holds files ukdyn did not write")
            else:
                shutil.rmtree(path)
                what = "backup" if m["kind"] == "old" else "temporary directory"
                done.append(f"removed the {what} {path} an interrupted run left")
        except OSError as exc:
            done.append(f"could not clean up {path}: {exc.strerror or exc}")
    for line in done:
        warnings.warn(line, RuntimeWarning, stacklevel=2)
    return done


# ------------------------------------------------------------------- checking
def _protected(resolved: Path) -> str | None:
    """Why ``resolved`` must never be replaced, or None."""
    cwd = Path.cwd().resolve()
    if resolved == Path(resolved.anchor):
        return "it is the root directory"
    homes: set[Path] = set()
    with contextlib.suppress(RuntimeError, KeyError):
        homes.add(Path.home())
    with contextlib.suppress(ImportError, KeyError, OSError):
        import pwd

        homes.add(Path(pwd.getpwuid(os.getuid()).pw_dir))
    for h in homes:
        with contextlib.suppress(OSError, RuntimeError):
            h = h.resolve()
            if h == resolved:
                return "it is your home directory"
            if h.is_relative_to(resolved):
                return "it contains your home directory"
    if cwd == resolved:
        return "it is the current directory"
    if cwd.is_relative_to(resolved):
        return "it contains the current directory"
    return None


def _nearest_existing(p: Path) -> Path:
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _check_writable(d: Path, out: Path) -> None:
    if not d.is_dir():
        raise OutputPathError(f"cannot create output directory {out}: {d} is a file, not a directory; choose another path")
    ok = os.access(d, os.W_OK | os.X_OK)
    if ok:  # os.access cannot see read-only mounts or everything root is refused: probe
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".ukdyn-probe-", dir=d))
        except OSError:
            ok = False
    if not ok:
        raise OutputPathError(f"cannot write output directory {out}: {d} is not writable; choose a directory you can write to")


def _check_replaceable(out: Path, overwrite: bool) -> None:
    """``out`` is an existing directory: may it be replaced?"""
    try:
        entries = [e.name for e in os.scandir(out)]
    except OSError as exc:
        raise OutputPathError(f"cannot read output directory {out}: {exc.strerror or exc}") from None
    if not entries:
        return
    if not overwrite:
        raise OutputExistsError(
            f"output directory {out} exists and is not empty; pass --overwrite "
            "(overwrite=True) to replace an earlier ukdyn output, or choose another directory"
        )
    if _read_marker(out) is None:
        raise OutputPathError(
            f"refusing to replace {out}: it has no {MARKER} marker, so ukdyn did not write it; "
            "choose a new directory (or delete it yourself)"
        )
    foreign = _foreign(out)
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise OutputPathError(
            f"refusing to replace {out}: it contains files ukdyn did not write ({shown}); "
            "move them out or choose another directory"
        )


def check_output_dir(out: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Check, before any work is done, that ``out`` can become an output directory.

    First restores or removes what an interrupted ukdyn run left in the parent
    directory (:func:`recover_interrupted`).  Then ``out`` must be new, an
    empty directory, or (with ``overwrite``) a directory ukdyn wrote (marker
    ``.ukdyn-output``) that holds no other files; its parent must be writable.

    Returns
    -------
    Path
        ``out`` as a Path.

    Raises
    ------
    OutputExistsError
        If ``out`` is a file, or a non-empty directory and not ``overwrite``.
    OutputPathError
        If ``out`` is a symbolic link, ``/``, the home directory, the current
        directory or one of its ancestors, lies under a file or in a directory
        that is not writable, or (with ``overwrite``) was not written by ukdyn
        or holds files ukdyn did not write.
    """
    out = Path(out)
    absout = Path(os.path.abspath(out))
    if out.is_symlink():
        raise OutputPathError(f"output path {out} is a symbolic link; give the directory itself or a new path")
    resolved = absout.resolve()
    why = _protected(resolved)
    if why:
        raise OutputPathError(f"refusing to write output into {out}: {why}; give a new sub-directory, e.g. --out results")
    parent = _nearest_existing(absout.parent)
    if parent == absout.parent and parent.is_dir():
        recover_interrupted(parent)
    if os.path.lexists(absout) and not absout.is_dir():
        raise OutputExistsError(f"output path {out} exists and is not a directory; choose another path")
    _check_writable(parent, out)
    if absout.is_dir():
        _check_replaceable(absout, overwrite)
    return out


# -------------------------------------------------------------------- writing
@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM (delivered right after) so that a swap of renames is not cut in two."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _swap_in(tmp: Path, out: Path, overwrite: bool) -> None:
    """Make ``tmp`` the directory ``out``; at every instant one of them is in place at ``out``."""
    if not os.path.lexists(out):
        os.rename(tmp, out)  # fails (ENOTEMPTY) if someone created a non-empty out meanwhile
        return
    if out.is_symlink() or not out.is_dir():
        raise OutputExistsError(f"output path {out} appeared while ukdyn was working and is not a directory")
    _check_replaceable(out, overwrite)  # again: files may have been added during the run
    backup = out.with_name(f".{out.name}.old-{_tag()}{secrets.token_hex(4)}")
    with _signals_deferred():
        os.rename(out, backup)
        try:
            os.rename(tmp, out)
        except BaseException:
            os.rename(backup, out)
            raise
    if _foreign(backup):  # a file added in the instant between the check and the rename: keep it
        warnings.warn(f"kept the previous output as {backup}: it holds files ukdyn did not write", RuntimeWarning, stacklevel=3)
        return
    shutil.rmtree(backup, ignore_errors=True)


@contextlib.contextmanager
def atomic_output_dir(out: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary directory that becomes ``out`` only if the block succeeds.

    The directory gets the marker ``.ukdyn-output`` (written first, completed
    with the list of files at the end).  On any exception, ``KeyboardInterrupt``
    included, the temporary directory is removed and ``out`` is left as it was;
    if the process is killed, the next run into the same parent cleans up
    (:func:`recover_interrupted`).

    Raises
    ------
    OutputExistsError, OutputPathError
        As :func:`check_output_dir` (checked again before the swap).
    """
    out = check_output_dir(out, overwrite=overwrite)
    absout = Path(os.path.abspath(out))
    absout.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{absout.name}.tmp-{_tag()}", dir=absout.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700; the result should follow the umask
        _write_marker(tmp, state="writing")
        yield tmp
        _write_marker(tmp, state="complete", files=_tree(tmp))
        _swap_in(tmp, absout, overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_csv(path: Path, columns: Mapping[str, np.ndarray], *, units: Mapping[str, str] | None = None) -> Path:
    """Write equal-length columns as CSV with a header row ``name [unit]``."""
    names = list(columns)
    arrays = [np.asarray(columns[n]) for n in names]
    lengths = {a.shape[0] for a in arrays}
    if len(lengths) != 1:
        raise ValueError(f"columns have different lengths: { {n: a.shape[0] for n, a in zip(names, arrays)} }")
    units = units or {}
    header = [f"{n} [{units[n]}]" if n in units else n for n in names]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in zip(*arrays):
            w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    return path


def write_rows_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> Path:
    """Write rows of mixed values as CSV with a header."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(list(header))
        w.writerows([list(r) for r in rows])
    return path


def write_json(path: Path, data: object) -> Path:
    """Write JSON (floats at full precision)."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=2, sort_keys=False)
        fh.write("\n")
    return path
