"""Progress of a sweep: rollouts done, rate and ETA, from the first second.

Chunks report partial counts while they run (every sub-batch of the batch
kernels, every case of the Python rollouts; on Dask through worker events), so
the rate is known long before the first chunk ends.  On a terminal the line is
redrawn every second (a tqdm bar when tqdm is installed); in a log (stderr not
a TTY) a plain line is written at the start and then about every 10 %.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import TextIO

__all__ = ["Progress"]


def _fmt_time(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = round(s)
    h, r = divmod(s, 3600)
    m, s = divmod(r, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Thread-safe counter of finished rollouts with a display.

    Parameters
    ----------
    total : int
        Rollouts of the study.
    done : int
        Rollouts already on disk (a resumed sweep).
    enabled : bool
    stream : file, optional
        Default ``sys.stderr``.
    """

    def __init__(
        self, total: int, *, done: int = 0, enabled: bool = True, stream: TextIO | None = None, label: str = "sweep"
    ) -> None:
        self.total, self.base, self.label = max(int(total), 1), int(done), label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._partial: dict[int, int] = {}
        self._finished = 0
        self._lock = threading.Lock()
        self._t0 = time.perf_counter()
        self._next_line = 0.1
        self._stop = threading.Event()
        self._bar = None
        self._thread: threading.Thread | None = None
        if not enabled:
            return
        if self.tty:
            try:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=self.total, initial=self.base, desc=label, unit="rollout", file=self.stream, dynamic_ncols=True
                )
            except ImportError:
                self._bar = None
        else:
            self._line(force=True)
        if self.tty:
            self._thread = threading.Thread(target=self._tick, name="ukdyn-sweep-progress", daemon=True)
            self._thread.start()

    # ----------------------------------------------------------------- counting
    @property
    def done(self) -> int:
        with self._lock:
            return self.base + self._finished + sum(self._partial.values())

    def partial(self, chunk: int, rows: int) -> None:
        """Chunk ``chunk`` has ``rows`` rows computed so far."""
        with self._lock:
            if chunk in self._partial or rows:
                self._partial[chunk] = max(self._partial.get(chunk, 0), int(rows))
        self._maybe_line()

    def chunk_done(self, chunk: int, rows: int) -> None:
        """Chunk ``chunk`` is on disk with ``rows`` rows."""
        with self._lock:
            self._partial.pop(chunk, None)
            self._finished += int(rows)
        self._maybe_line()

    def restart_chunk(self, chunk: int) -> None:
        """A chunk is recomputed (its worker died): forget its partial count."""
        with self._lock:
            self._partial.pop(chunk, None)

    def rate(self) -> float:
        el = time.perf_counter() - self._t0
        return (self.done - self.base) / el if el > 0 else 0.0

    def text(self) -> str:
        d = self.done
        r = self.rate()
        eta = (self.total - d) / r if r > 0 else float("inf")
        el = time.perf_counter() - self._t0
        return (
            f"{self.label}: {d}/{self.total} rollouts ({100 * d / self.total:.1f} %), {r:,.0f}/s, "
            f"elapsed {_fmt_time(el)}, ETA {_fmt_time(eta)}"
        )

    # ----------------------------------------------------------------- display
    def _line(self, *, force: bool = False) -> None:
        self.stream.write("  " + self.text() + "\n")
        self.stream.flush()

    def _maybe_line(self) -> None:
        if not self.enabled or self.tty:
            return
        frac = self.done / self.total
        if frac >= self._next_line - 1e-12:
            while self._next_line <= frac + 1e-12:
                self._next_line += 0.1
            self._line()

    def _draw(self) -> None:
        if self._bar is not None:
            self._bar.n = self.done
            self._bar.set_postfix_str(
                f"ETA {_fmt_time((self.total - self.done) / self.rate()) if self.rate() else '?'}", refresh=False
            )
            self._bar.refresh()
        else:
            self.stream.write("\r  " + self.text() + " ")
            self.stream.flush()

    def _tick(self) -> None:
        while not self._stop.wait(1.0):
            self._draw()

    def close(self) -> None:
        if not self.enabled:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        if self.tty:
            self._draw()
            if self._bar is not None:
                self._bar.close()
            else:
                self.stream.write("\n")
        elif self.done < self.total or self._next_line <= 1.0 + 1e-12:
            self._line()
