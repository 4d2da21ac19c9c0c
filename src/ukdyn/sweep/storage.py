"""Results on disk: one Parquet file per chunk, a manifest, the final table.

Layout of an output directory::

    DIR/manifest.json            study fingerprint, layout, chunks done (rows, SHA-256)
    DIR/scenario.toml            the scenario text as given
    DIR/chunks/chunk-000042.parquet
    DIR/results.parquet          every row, in rollout order (when the sweep is complete)
    DIR/summary.json, DIR/figures/   (ukdyn.sweep.report)

Every file is written to a temporary name in the same directory and renamed
(``os.replace``, atomic on POSIX), so a killed sweep leaves whole chunks or
none.  Files are not fsync'ed (that costs more than a small chunk on a busy
disk); after a machine crash a chunk that did not reach the disk whole has no
readable Parquet footer or the wrong row count, and is recomputed.  Restarted with the same
scenario, :class:`ChunkStore` finds the chunks that are there (checked against their row count) and only the missing ones are
computed; the final table is the chunks concatenated in chunk order, so it is
bit-identical to an uninterrupted run.  It is written while the chunks arrive
(each chunk appended once all before it are in, from the table just stored, not
read back), so little of it is left for the end of the run.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputExistsError, OutputPathError, UkdynError
from ..io import _protected
from .layout import Layout
from .schema import Scenario

__all__ = ["FORMAT", "ChunkStore", "MissingDependencyError", "ResultReader", "read_results", "require_pyarrow"]

FORMAT = "ukdyn-sweep/1"
_ROW_GROUP = 1 << 16
_MANIFEST_EVERY = 1.0  # seconds between rewrites of the manifest while chunks arrive


class MissingDependencyError(UkdynError, ImportError):
    """An optional package of the ``sweep`` extra is not installed."""


def require_pyarrow():
    """Import pyarrow (and pyarrow.parquet) or say which extra installs it."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            "ukdyn sweep stores results as Parquet and needs pyarrow: pip install 'ukdyn[sweep]'"
        ) from exc
    return pa, pq


def _atomic_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic_parquet(path: Path, table) -> str:
    """Write a chunk's table atomically; returns the file's SHA-256.

    Without dictionary encoding: the columns of a chunk are mostly distinct floats, for which it
    costs half of the write's CPU and makes the file larger (``results.parquet`` keeps the default).
    """
    _, pq = require_pyarrow()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="zstd", row_group_size=_ROW_GROUP, use_dictionary=False)
        return _publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _publish(tmp: str, path: Path) -> str:
    """SHA-256 of the finished temporary file, then renamed into place (atomic)."""
    h = hashlib.sha256()
    with open(tmp, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):  # 1 MB at a time, not the whole file in memory
            h.update(block)
    os.replace(tmp, path)
    return h.hexdigest()


class ListColumn:
    """A column of variable-length float64 arrays (a history per row), stored as an Arrow list column."""

    def __init__(self, items: list) -> None:
        self.items = [np.asarray(x, dtype=np.float64).ravel() for x in items]

    def __len__(self) -> int:
        return len(self.items)

    def arrow(self):
        pa, _ = require_pyarrow()
        offsets = np.zeros(len(self.items) + 1, dtype=np.int32)
        np.cumsum([x.size for x in self.items], out=offsets[1:])
        values = np.concatenate(self.items) if self.items else np.empty(0)
        return pa.ListArray.from_arrays(pa.array(offsets), pa.array(values, type=pa.float64()))


def list_column(table, name: str) -> list[np.ndarray]:
    """The arrays of a list column of a result table (:class:`ListColumn`), one per row."""
    col = table.column(name).combine_chunks()
    offsets = col.offsets.to_numpy()
    values = col.values.to_numpy(zero_copy_only=False)
    return [values[offsets[r] : offsets[r + 1]] for r in range(len(col))]


def to_table(cols: dict):
    """An Arrow table of result columns (text columns as strings, histories as lists, the rest as their NumPy type)."""
    pa, _ = require_pyarrow()
    arrays, names = [], []
    for k, v in cols.items():
        if isinstance(v, ListColumn):
            arrays.append(v.arrow())
            names.append(k)
            continue
        v = np.asarray(v)
        arrays.append(pa.array(v.tolist(), type=pa.string()) if v.dtype == object else pa.array(v))
        names.append(k)
    return pa.table(arrays, names=names)


_OWN = frozenset({"manifest.json", "scenario.toml", "results.parquet", "summary.json", "chunks", "figures"})
"""Entries of a sweep directory that ``--overwrite`` may remove (anything else is refused)."""


class ChunkStore:
    """The output directory of one sweep (see the module docstring).

    Parameters
    ----------
    out : path
    scenario : Scenario
    layout : Layout
    overwrite : bool
        Remove a previous *different* study's results instead of refusing.

    Raises
    ------
    OutputExistsError
        ``out`` holds something else (a file, a non-sweep directory, or a sweep
        of another scenario or chunk size) and ``overwrite`` is False.
    """

    def __init__(self, out: str | os.PathLike, scenario: Scenario, layout: Layout, *, overwrite: bool = False) -> None:
        self.out = Path(out)
        self.scenario = scenario
        self.layout = layout
        self.chunk_dir = self.out / "chunks"
        self.manifest_path = self.out / "manifest.json"
        self.resumed = False
        self._final: _FinalTable | None = None
        self._manifest_written = 0.0
        if self.out.is_symlink():
            raise OutputPathError(f"output path {self.out} is a symbolic link; give the directory itself or a new path")
        why = _protected(Path(os.path.abspath(self.out)).resolve())
        if why:
            raise OutputPathError(
                f"refusing to write a sweep into {self.out}: {why}; give a new sub-directory, e.g. --out sweep-results"
            )
        if self.out.exists() and not self.out.is_dir():
            raise OutputExistsError(f"output path {self.out} exists and is not a directory; choose another --out")
        man = self._read_manifest()
        if man is not None:
            same = man.get("fingerprint") == scenario.fingerprint and man.get("chunk_size") == layout.chunk_size
            if not same and not overwrite:
                why = (
                    "another scenario"
                    if man.get("fingerprint") != scenario.fingerprint
                    else f"chunk size {man.get('chunk_size')} (this run: {layout.chunk_size})"
                )
                raise OutputExistsError(
                    f"{self.out} holds a sweep of {why}; rerun with the same scenario and "
                    "chunk size to resume it, or pass --overwrite (or another --out)"
                )
            if same:
                self.resumed = True
            else:
                self._clear()
                man = None
        elif self.out.is_dir() and any(self.out.iterdir()):
            raise OutputExistsError(
                f"output directory {self.out} exists, is not empty and holds no sweep "
                "manifest, so ukdyn did not write it; choose another --out"
            )
        self.chunk_dir.mkdir(parents=True, exist_ok=True)
        for tmp in [*self.out.glob(".*.tmp"), *self.chunk_dir.glob(".*.tmp")]:  # left by a killed run
            tmp.unlink(missing_ok=True)
        self.manifest = man or {
            "format": FORMAT,
            "fingerprint": scenario.fingerprint,
            "study": scenario.data["study"].get("name"),
            "kind": scenario.kind,
            "n_cases": layout.n_cases,
            "n_rows": layout.n_rows,
            "chunk_size": layout.chunk_size,
            "n_chunks": layout.n_chunks,
            "controllers": list(layout.controllers),
            "perturbations": scenario.data.get("perturbations", {}),
            "chunks": {},
            "complete": False,
        }
        if man is None:
            _atomic_bytes(self.out / "scenario.toml", scenario.text.encode())
            self._write_manifest()

    # ------------------------------------------------------------------ manifest
    def _read_manifest(self) -> dict | None:
        try:
            man = json.loads(self.manifest_path.read_text())
        except (FileNotFoundError, NotADirectoryError):
            return None
        except (json.JSONDecodeError, UnicodeDecodeError):
            return {"format": "corrupt"}
        return man if man.get("format") == FORMAT else {"format": "unknown"}

    def _write_manifest(self) -> None:
        _atomic_bytes(self.manifest_path, json.dumps(self.manifest, indent=1).encode())
        self._manifest_written = time.monotonic()

    def _clear(self) -> None:
        foreign = sorted(
            p.name for p in self.out.iterdir() if p.name not in _OWN and not (p.name.startswith(".") and p.name.endswith(".tmp"))
        )
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutputPathError(
                f"refusing to replace the sweep in {self.out}: it contains files ukdyn did not "
                f"write ({shown}); move them out or choose another --out"
            )
        for p in self.out.iterdir():
            shutil.rmtree(p) if p.is_dir() else p.unlink()

    def chunk_path(self, c: int) -> Path:
        return self.chunk_dir / f"chunk-{c:06d}.parquet"

    # ------------------------------------------------------------------ chunks
    def done(self) -> set[int]:
        """Chunks whose file is present with the expected number of rows."""
        _, pq = require_pyarrow()
        out = set()
        for c in range(self.layout.n_chunks):
            p = self.chunk_path(c)
            if not p.is_file():
                continue
            try:
                rows = pq.ParquetFile(p).metadata.num_rows
            except Exception:  # noqa: BLE001 - an unreadable file is recomputed
                continue
            if rows == self.layout.rows_in_chunk(c):
                out.add(c)
        return out

    def write_chunk(self, c: int, cols: dict) -> None:
        """Store chunk c (atomically) and record it in the manifest."""
        table = to_table(cols)
        if table.num_rows != self.layout.rows_in_chunk(c):
            raise RuntimeError(f"chunk {c} has {table.num_rows} rows, expected {self.layout.rows_in_chunk(c)}")
        digest = _atomic_parquet(self.chunk_path(c), table)
        self.manifest["chunks"][str(c)] = {"rows": table.num_rows, "sha256": digest}
        # the manifest's chunk list is a record (a restart finds the chunks by their files): rewritten
        # at most once a second, and by finalize
        if time.monotonic() - self._manifest_written >= _MANIFEST_EVERY:
            self._write_manifest()
        if self._final is None:
            self._final = _FinalTable(self)
        try:
            self._final.add(c, table)
        except BaseException:
            self._final = None  # (removed its temporary file); finalize starts over from the chunk files
            raise

    def finalize(self, notes: list[str]) -> Path:
        """Complete ``results.parquet`` (the chunks in order); mark the manifest complete."""
        missing = sorted(set(range(self.layout.n_chunks)) - self.done())
        if missing:
            raise RuntimeError(f"cannot finalize {self.out}: chunks {missing[:10]} are missing")
        final, self._final = self._final or _FinalTable(self), None
        digest = final.finish()
        for c in range(self.layout.n_chunks):  # chunks of a run killed before its manifest was rewritten
            if str(c) not in self.manifest["chunks"]:
                p = self.chunk_path(c)
                self.manifest["chunks"][str(c)] = {
                    "rows": self.layout.rows_in_chunk(c),
                    "sha256": hashlib.sha256(p.read_bytes()).hexdigest(),
                }
        self.manifest.update(complete=True, results_sha256=digest, engine=notes)
        self._write_manifest()
        return self.out / "results.parquet"

    def abort(self) -> None:
        """Drop the partly written final table (the chunks on disk are kept)."""
        final, self._final = self._final, None
        if final is not None:
            final.abort()
        try:
            self._write_manifest()  # the chunks written since its last rewrite
        except OSError:  # a full disk: the chunks are found by their files anyway
            pass


class _FinalTable:
    """``results.parquet`` written while the chunks arrive: the chunks in order, in row groups of
    exactly ``_ROW_GROUP`` rows, to a temporary file renamed into place by :meth:`finish`.

    A chunk is appended as soon as every chunk before it is in: computed ones from the table just
    written (not read back), ones of an earlier run from their file.  Chunks that finish out of
    order (Dask) wait in memory, at most those in flight.  The row groups do not follow the chunk
    boundaries, so the file is byte-identical for every chunk size, backend and restart.
    """

    def __init__(self, store: ChunkStore) -> None:
        self.store = store
        self.path = store.out / "results.parquet"
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=store.out)
        os.close(fd)
        self.next = 0
        self.pending: dict[int, Any] = {}
        self.writer: Any = None  # a pyarrow ParquetWriter once the first chunk is in
        self.schema: Any = None
        self.buf: list = []
        self.nbuf = 0

    def _on_disk(self, c: int):
        """Chunk c from its file, if it is there whole (else None: it is still to be computed)."""
        _, pq = require_pyarrow()
        p = self.store.chunk_path(c)
        try:
            if pq.ParquetFile(p).metadata.num_rows != self.store.layout.rows_in_chunk(c):
                return None
        except Exception:  # noqa: BLE001 - missing or unreadable: recomputed, it arrives later
            return None
        return pq.read_table(p)

    def add(self, c: int | None = None, table=None) -> None:
        """Chunk ``c`` is stored (``table``: its rows); append every chunk that is now next in order."""
        if c is not None:
            self.pending[c] = table
        try:
            while self.next < self.store.layout.n_chunks:
                t = self.pending.pop(self.next, None)
                if t is None:
                    t = self._on_disk(self.next)
                    if t is None:
                        return
                self._append(t)
                self.next += 1
        except BaseException:
            self.abort()
            raise

    def _append(self, t) -> None:
        _, pq = require_pyarrow()
        if self.writer is None:
            # the schema as the chunk files store it (as read back), whatever the first table's origin
            self.schema = pq.read_schema(self.store.chunk_path(0))
            self.writer = pq.ParquetWriter(self.tmp, self.schema, compression="zstd")
        if not t.schema.equals(self.schema):
            t = t.cast(self.schema)
        self.buf.append(t)
        self.nbuf += t.num_rows
        while self.nbuf >= _ROW_GROUP:
            whole = _concat(self.buf)
            self.writer.write_table(whole.slice(0, _ROW_GROUP), row_group_size=_ROW_GROUP)
            rest = whole.slice(_ROW_GROUP)
            self.buf, self.nbuf = [rest], rest.num_rows

    def finish(self) -> str:
        """Append the rest (from the chunk files), close, rename into place; returns the file's SHA-256."""
        self.add()
        try:
            if self.next != self.store.layout.n_chunks:
                raise RuntimeError(f"cannot finalize {self.store.out}: chunk {self.next} is missing or unreadable")
            if self.nbuf:
                self.writer.write_table(_concat(self.buf), row_group_size=_ROW_GROUP)
            self.writer.close()
            self.writer = None
            return _publish(self.tmp, self.path)
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        if self.writer is not None:
            try:
                self.writer.close()
            except Exception:  # noqa: BLE001 - removing it anyway
                pass
            self.writer = None
        self.pending.clear()
        self.buf = []
        Path(self.tmp).unlink(missing_ok=True)


def _concat(tables: list):
    """One contiguous table of ``tables``."""
    pa, _ = require_pyarrow()
    return pa.concat_tables(tables).combine_chunks()


def _manifest_of(out: Path) -> dict:
    try:
        return json.loads((out / "manifest.json").read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{out} holds no sweep (no manifest.json); run `ukdyn sweep SCENARIO --out {out}`") from None


def _result_files(out: Path, man: dict) -> list[Path]:
    """``results.parquet`` of a complete sweep, else the chunk files present (in chunk order)."""
    if (out / "results.parquet").is_file() and man.get("complete"):
        return [out / "results.parquet"]
    files = sorted((out / "chunks").glob("chunk-*.parquet"))
    if not files:
        raise FileNotFoundError(f"{out} holds no chunks yet")
    return files


class ResultReader:
    """The stored rows of a sweep directory, read a few columns and one row group at a time.

    The same rows as :func:`read_results` (``results.parquet``, else the chunks
    present, in order), but never the whole table: memory is one row group
    (at most ``_ROW_GROUP`` rows) of the columns asked for.

    Parameters
    ----------
    out : str or os.PathLike
        The sweep's output directory.

    Attributes
    ----------
    manifest : dict
    schema : pyarrow.Schema
    num_rows : int

    Raises
    ------
    FileNotFoundError
        ``out`` holds no sweep manifest, or no rows yet.
    """

    def __init__(self, out: str | os.PathLike) -> None:
        _, pq = require_pyarrow()
        self.out = Path(out)
        self.manifest = _manifest_of(self.out)
        self.files = _result_files(self.out, self.manifest)
        self.schema = pq.read_schema(self.files[0])
        self.num_rows = sum(pq.ParquetFile(f).metadata.num_rows for f in self.files)

    def batches(self, columns: list[str]):
        """Record batches of ``columns``, in row order, one row group at a time."""
        _, pq = require_pyarrow()
        for f in self.files:
            pf = pq.ParquetFile(f)
            if pf.schema_arrow != self.schema:
                raise ValueError(f"{f} does not have the columns of {self.files[0]}; remove it and rerun the sweep")
            for g in range(pf.num_row_groups):  # (iter_batches buffers several row groups: 4x the memory)
                yield from pf.read_row_group(g, columns=columns, use_threads=False).to_batches()


def read_results(out: str | os.PathLike):
    """The result table of a sweep directory: ``results.parquet``, else the chunks present (in order).

    Parameters
    ----------
    out : str or os.PathLike
        The sweep's output directory.

    Returns
    -------
    (pyarrow.Table, dict)
        The table and the manifest.

    Raises
    ------
    FileNotFoundError
        ``out`` holds no sweep manifest.
    """
    pa, pq = require_pyarrow()
    out = Path(out)
    man = _manifest_of(out)
    files = _result_files(out, man)
    if files[0].name == "results.parquet":
        return pq.read_table(files[0]), man
    return pa.concat_tables([pq.read_table(f) for f in files]).combine_chunks(), man
