"""The input of the code generator: every expression of the closed loop, in plain symbols."""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from ..integrators import RK4, ButcherTableau

__all__ = ["ClosedLoopSpec"]


@dataclass
class ClosedLoopSpec:
    """Everything the generator needs, already in plain symbols.

    All expressions use ``_t``, ``_q{i}``, ``_v{i}`` (q'), ``_p{j}`` and
    ``_ang_{name}`` (unwrapped angle signals, whose raw expressions of ``_t`` are in ``angles``).
    """

    n: int
    param_names: list[str]
    plant_M: sp.Matrix
    plant_Q: sp.Matrix
    plant_A: sp.Matrix
    plant_b: sp.Matrix
    plant_B: sp.Matrix | None
    law: dict | None = None  # keys M, Q, A, b, B, singular_rtol, input_rtol
    angles: list[tuple[str, sp.Expr]] = field(default_factory=list)  # (name, raw angle expr of _t)
    outputs: list[tuple[str, sp.Expr]] = field(default_factory=list)
    position_residuals: list[sp.Expr] = field(default_factory=list)  # f(q, t) of the plant (drift, code 8)
    tableau: ButcherTableau = RK4
    key: str = ""

    @property
    def n_inputs(self) -> int:
        if self.law is None or self.plant_B is None:
            return 0
        return int(self.plant_B.shape[1])
