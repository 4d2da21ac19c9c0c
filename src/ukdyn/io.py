"""Writing results: CSV/JSON tables and output directories that appear whole or not at all."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from .errors import OutputExistsError

__all__ = ["atomic_output_dir", "check_output_dir", "write_csv", "write_json", "write_rows_csv"]


def check_output_dir(out: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Check, before any work is done, that ``out`` can become an output directory.

    Raises
    ------
    OutputExistsError
        If ``out`` is an existing file, or a non-empty directory and not ``overwrite``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"output path {out} exists and is not a directory; choose another path")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputExistsError(f"output directory {out} exists and is not empty; "
                                "pass --overwrite (overwrite=True) or choose another")
    return out


@contextlib.contextmanager
def atomic_output_dir(out: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary directory that becomes ``out`` only if the block succeeds.

    On any exception the temporary directory is removed and ``out`` is left
    as it was (absent, or untouched when it existed).

    Raises
    ------
    OutputExistsError
        If ``out`` is a file, or exists, is not empty, and ``overwrite`` is False.
    """
    out = check_output_dir(out, overwrite=overwrite).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700; the result should follow the umask
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        backup = out.with_name(f".{out.name}.old-{os.getpid()}")
        out.rename(backup)
        tmp.rename(out)
        shutil.rmtree(backup, ignore_errors=True)
    else:
        tmp.rename(out)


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
