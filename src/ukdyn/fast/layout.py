"""Data layout of a generated module: sizes, names, array offsets and the SIMD chunk's rows.

The printers (:mod:`ukdyn.fast.printers`) take their offsets from here instead of from long
argument lists: :class:`Layout` for the arrays of the scalar functions (state ``z``, parameters
``p``, angle scratch ``s``, inputs, outputs, constraint residuals) and :class:`ChunkLayout` for the
rows of the flat buffer ``B`` of the SIMD batch kernel (row r, lane l at ``B[r * VW + l]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from .spec import ClosedLoopSpec

__all__ = ["VW", "Layout", "ChunkLayout", "chunk_layout"]

VW = 8
"""Rollouts per SIMD chunk (lanes); AVX2 holds 4 doubles, two registers per operation overlap."""


@dataclass(frozen=True)
class Layout:
    """Sizes, names and array offsets of the generated scalar functions.

    ``z`` is the state [q; q'] (Eq. (91)): q_i at ``z[i]``, q'_i at ``z[n + i]``; parameter j
    (``_p{j}``) at ``p[j]`` in the order of ``param_names``; the angle-unwrapping scratch
    ``s`` holds [last angle, branch offset] (slots ``ANGLE_LAST``, ``ANGLE_OFFSET``).
    """

    n: int
    n_inputs: int
    param_names: tuple[str, ...]
    angle_names: tuple[str, ...]
    output_names: tuple[str, ...]
    n_residuals: int  # holonomic constraints f(q, t) of the plant (drift monitor)

    ANGLE_LAST = 0
    ANGLE_OFFSET = 1

    @classmethod
    def of(cls, spec: ClosedLoopSpec) -> Layout:
        """The layout of the module generated from ``spec``."""
        return cls(
            n=spec.n,
            n_inputs=spec.n_inputs,
            param_names=tuple(spec.param_names),
            angle_names=tuple(a for a, _ in spec.angles),
            output_names=tuple(o for o, _ in spec.outputs),
            n_residuals=len(spec.position_residuals),
        )

    @property
    def nz(self) -> int:
        """Length of the state z = [q; q']."""
        return 2 * self.n

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

    def q_slot(self, i: int) -> int:
        """Offset of q_i in z."""
        return i

    def v_slot(self, i: int) -> int:
        """Offset of q'_i in z."""
        return self.n + i


@dataclass(frozen=True)
class ChunkLayout:
    """Rows of the flat buffer ``B`` of one SIMD chunk (``VW`` rollouts, one per lane).

    X state at t_n, Y stage state, K[i] stage slopes, QD q'' of ``_vrhs``, PR parameters,
    PPR parameter-only values (``prepare``), ACC output sums of squares, BAD rollout to rerun,
    FL lane to redo by the scalar ``_rhs``, LIM blow-up limit, F0 f(q0, t0) per constraint then
    the drift limit, CR values crossing from the lane-by-lane loop to the vector loop (by name),
    TR the stage's time-only values and TB the time-only values per stage time (per lane, only
    when they use a parameter).
    """

    X: tuple[int, ...]
    Y: tuple[int, ...]
    K: tuple[tuple[int, ...], ...]
    QD: tuple[int, ...]
    PR: tuple[int, ...]
    PPR: tuple[int, ...]
    ACC: tuple[int, ...]
    BAD: int
    FL: int
    LIM: int
    F0: tuple[int, ...]
    CR: Mapping[str, int]
    TR: tuple[int, ...]
    TB: Mapping[int | str, tuple[int, ...]]
    rows: int


class _Rows:
    """Consecutive row allocation: the rows of one kind are contiguous (copies loop over them)."""

    def __init__(self) -> None:
        self.n = 0

    def take(self, k: int) -> tuple[int, ...]:
        r = tuple(range(self.n, self.n + k))
        self.n += k
        return r


def chunk_layout(
    layout: Layout,
    *,
    stages: int,
    n_hoisted: int,
    cross: Sequence[str],
    n_time: int,
    shared_time: bool,
    time_keys: Sequence[int | str],
) -> ChunkLayout:
    """Allocate the rows of :class:`ChunkLayout` in their fixed order.

    ``cross`` names the values of the lane-by-lane loop used by the vector loop, ``n_time`` the
    number of time-only values, ``time_keys`` the stage times ("A" for t_n, then the first stage
    of each distinct nonzero c) whose time-only values get rows when not ``shared_time``.
    """
    nz, rows = layout.nz, _Rows()
    X, Y = rows.take(nz), rows.take(nz)
    K = tuple(rows.take(nz) for _ in range(stages))
    QD = rows.take(layout.n)
    PR, PPR = rows.take(layout.n_params), rows.take(n_hoisted)
    ACC = rows.take(layout.n_outputs)
    BAD, FL, LIM = rows.take(3)
    nf = layout.n_residuals
    F0 = rows.take(nf + 1) if nf else ()
    CR = dict(zip(cross, rows.take(len(cross))))
    TR = rows.take(n_time) if not shared_time else ()
    TB = {key: rows.take(n_time) for key in time_keys} if not shared_time else {}
    return ChunkLayout(
        X=X, Y=Y, K=K, QD=QD, PR=PR, PPR=PPR, ACC=ACC, BAD=BAD, FL=FL, LIM=LIM, F0=F0, CR=CR, TR=TR, TB=TB, rows=rows.n
    )
