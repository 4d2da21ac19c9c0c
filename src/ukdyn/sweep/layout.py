"""Which rollouts a study has, how they are cut into chunks, and their random numbers.

A study is a list of *cases*, numbered 0..n_cases−1 in a fixed order; each
case runs every controller of the study (one result row per controller), so
all controllers see the same perturbed case (common random numbers, as in
:func:`ukdyn.control.robustness_study`).

* tracking studies: case = (trajectory j, grid point g, run i), row-major;
* robustness studies: case = (trajectory j, run i) with i = −1 the ideal case
  when ``include_ideal`` (the order of :func:`~ukdyn.control.robustness_study`).

The random numbers of a case come from ``numpy.random.SeedSequence([seed,
*key])`` with key = (j, g, i) or (j, i): they depend on the seed and on the
case only, never on the chunk, the chunk size, the worker or the cluster, so
results are bit-identical for any of those.

* tracking studies: random perturbation r (in file order) takes the 64-bit
  word r of ``SeedSequence([seed, j, g, i]).generate_state(n, uint64)`` as
  u = (w >> 11 + ½)·2⁻⁵³ ∈ (0, 1): uniform = low + (high − low)·u, normal =
  mean + std·Φ⁻¹(u) (``scipy.special.ndtri``).  :func:`case_states` computes
  the SeedSequence states of a whole chunk at once (the same numbers as
  NumPy's, tested word for word), much faster than a Generator per case.
* robustness studies: ``default_rng([seed, j, i])``, exactly what
  :func:`~ukdyn.control.robustness_study` draws.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["Layout", "case_rng", "case_states", "case_uniforms", "default_chunk_size", "layout_of"]

_M32 = np.uint64(0xFFFFFFFF)
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = np.uint64(0xCA01F9DD), np.uint64(0x4973F715)
_SHIFT = np.uint64(16)


def case_rng(seed: int, key: tuple[int, ...]) -> np.random.Generator:
    """The random generator of one case: ``default_rng(SeedSequence([seed, *key]))``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *(int(k) for k in key)]))


def _words(x: int) -> list[int]:
    """A non-negative int as little-endian 32-bit words, as SeedSequence reads it (0 -> [0])."""
    x = int(x)
    if x < 0:
        raise ValueError(f"seed and keys must be >= 0, got {x}")
    out = []
    while True:
        out.append(x & 0xFFFFFFFF)
        x >>= 32
        if not x:
            return out


def case_states(seed: int, keys: np.ndarray, n_words: int) -> np.ndarray:
    """``SeedSequence([seed, *key]).generate_state(n_words)`` for every row of ``keys`` at once.

    Parameters
    ----------
    seed : int
        >= 0.
    keys : ndarray of int, shape (B, k)
        Case keys, each entry in [0, 2³²).
    n_words : int

    Returns
    -------
    ndarray of uint32, shape (B, n_words)
        Word for word NumPy's SeedSequence (pool size 4; the hash of its entropy pool).
    """
    keys = np.asarray(keys, dtype=np.int64)
    if keys.ndim != 2 or np.any(keys < 0) or np.any(keys >= 2**32):
        raise ValueError("keys must be a 2-D array of integers in [0, 2**32)")
    B = keys.shape[0]
    sw = _words(seed)
    E = np.concatenate([np.tile(np.array(sw, np.uint64), (B, 1)), keys.astype(np.uint64)], axis=1)
    L = E.shape[1]
    h = _INIT_A

    def hashmix(v: np.ndarray) -> np.ndarray:
        nonlocal h
        v = (v ^ np.uint64(h)) & _M32
        h = (h * _MULT_A) & 0xFFFFFFFF
        v = (v * np.uint64(h)) & _M32
        return v ^ (v >> _SHIFT)

    def mix(x: npt.NDArray[np.uint64], y: npt.NDArray[np.uint64]) -> np.ndarray:
        r = (_MIX_L * x - _MIX_R * y) & _M32
        return r ^ (r >> _SHIFT)

    pool = [hashmix(E[:, i] if i < L else np.zeros(B, np.uint64)) for i in range(4)]
    for s in range(4):
        for d in range(4):
            if s != d:
                pool[d] = mix(pool[d], hashmix(pool[s]))
    for s in range(4, L):
        for d in range(4):
            pool[d] = mix(pool[d], hashmix(E[:, s]))
    hb = _INIT_B
    out = np.empty((B, n_words), np.uint32)
    for i in range(n_words):
        v = (pool[i % 4] ^ np.uint64(hb)) & _M32
        hb = (hb * _MULT_B) & 0xFFFFFFFF
        v = (v * np.uint64(hb)) & _M32
        out[:, i] = v ^ (v >> _SHIFT)
    return out


def case_uniforms(seed: int, keys: np.ndarray, n: int) -> np.ndarray:
    """n uniforms in (0, 1) per case, shape (B, n): u = ((w >> 11) + ½)·2⁻⁵³ of the uint64 words
    ``SeedSequence([seed, *key]).generate_state(n, numpy.uint64)``."""
    st = case_states(seed, keys, 2 * n).astype(np.uint64)
    w = st[:, 0::2] | (st[:, 1::2] << np.uint64(32))  # little-endian pairs, as generate_state(dtype=uint64)
    return ((w >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def default_chunk_size(kind: str, n_cases: int) -> int:
    """Cases per chunk when the scenario does not say: about 64 chunks, bounded.

    It depends on the study only (not on the number of workers), so that the
    same command always cuts the same chunks and a restart can resume.
    Tracking chunks go through the batch kernels (1024 to 4096 rollouts: a chunk's
    fixed cost, one Parquet file and a manifest update, stays below 1 %);
    robustness chunks run Python rollouts (1 to 8 cases).
    """
    lo, hi = (1024, 4096) if kind == "tracking" else (1, 8)
    return int(min(hi, max(lo, math.ceil(n_cases / 64))))


@dataclass(frozen=True)
class Layout:
    """The cases of a study and their chunks.

    Attributes
    ----------
    kind : {"tracking", "robustness"}
    n_trajectories : int
    n_grid : int
        Grid points (product of the grid sizes; 1 without grids).
    runs : int
    include_ideal : bool
    controllers : tuple of str
    chunk_size : int
        Cases per chunk.
    """

    kind: str
    n_trajectories: int
    n_grid: int
    runs: int
    include_ideal: bool
    controllers: tuple[str, ...]
    chunk_size: int

    @property
    def per_trajectory(self) -> int:
        return self.n_grid * self.runs + int(self.include_ideal)

    @property
    def n_cases(self) -> int:
        return self.n_trajectories * self.per_trajectory

    @property
    def n_rows(self) -> int:
        """Result rows (rollouts): one per case and controller."""
        return self.n_cases * len(self.controllers)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_cases // self.chunk_size)

    def chunk(self, c: int) -> range:
        """Case numbers of chunk c."""
        if not 0 <= c < self.n_chunks:
            raise IndexError(f"chunk {c} out of range 0..{self.n_chunks - 1}")
        return range(c * self.chunk_size, min((c + 1) * self.chunk_size, self.n_cases))

    def rows_in_chunk(self, c: int) -> int:
        return len(self.chunk(c)) * len(self.controllers)

    def case(self, k: int) -> tuple[int, int, int]:
        """(trajectory j, grid point g, run i) of case k; i = −1 is the ideal case."""
        j, r = divmod(k, self.per_trajectory)
        if self.include_ideal:
            if r == 0:
                return j, 0, -1
            r -= 1
        g, i = divmod(r, self.runs)
        return j, g, i

    def key(self, k: int) -> tuple[int, ...]:
        """The seed key of case k: (j, g, i) for tracking, (j, i) for robustness."""
        j, g, i = self.case(k)
        return (j, i) if self.kind == "robustness" else (j, g, i)

    def chunks(self) -> Iterator[int]:
        return iter(range(self.n_chunks))


def grid_points(data: dict) -> list[tuple[str, str, list[float]]]:
    """The grid perturbations of a tracking scenario: (group, name, values), in file order."""
    out = []
    for group in ("parameters", "q0", "qd0"):
        for name, spec in data.get("perturbations", {}).get(group, {}).items():
            if "grid" in spec:
                out.append((group, name, [float(v) for v in spec["grid"]]))
    return out


def layout_of(data: dict, *, chunk_size: int | None = None) -> Layout:
    """The layout of a validated scenario's data (``chunk_size`` overrides the file's)."""
    st = data["study"]
    kind = st["kind"]
    n_traj = max(1, len(data.get("trajectory", [])))
    n_grid = int(np.prod([len(v) for _, _, v in grid_points(data)])) if kind == "tracking" else 1
    ideal = bool(st.get("include_ideal", False)) if kind == "robustness" else False
    ctrls = tuple(data["controller"]["names"])
    probe = Layout(kind, n_traj, n_grid, int(st["runs"]), ideal, ctrls, 1)
    cs = chunk_size or st.get("chunk_size") or default_chunk_size(kind, probe.n_cases)
    return Layout(kind, n_traj, n_grid, int(st["runs"]), ideal, ctrls, int(cs))
