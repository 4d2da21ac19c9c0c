"""Underactuation Equivalence Principle (UEP), Eqs. (29)–(39), and input recovery.

The inputs enter as Q_u = B_u u (Eq. 29).  With N_u = ker(B_uᵀ) (Eq. 30), the
underactuation is the acceleration constraint N_uᵀ (M q'' - Q_b) = 0 (Eqs. 33–35),
whose own constraint force is zero (Eqs. 36–37).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import sympy as sp

from .constraints import AccelerationConstraint, Constraint
from .coordinates import Coordinates
from .errors import ModelError, ShapeError, UnrealizableTrajectoryError
from .expressions import as_matrix
from .validation import as_float, as_float_array, as_int, as_tolerance, check_instance, refuses_text

__all__ = [
    "input_null_space",
    "input_null_space_numeric",
    "underactuation_constraint",
    "underactuation_terms",
    "ratio_constraint",
    "InputRecovery",
    "recover_inputs",
]


@refuses_text()
def input_null_space(B_u: sp.MatrixBase) -> sp.Matrix:
    """Symbolic N_u = ker(B_uᵀ), shape (n, m_u), Eq. (30).

    The basis is SymPy's reduced-row-echelon one (a free variable set to 1),
    entries simplified; e.g. the unicycle gives [-tan θ, 1, 0]ᵀ, Eq. (72).
    m_u = n - rank(B_u) is the degree of underactuation.

    Parameters
    ----------
    B_u : sympy.Matrix, shape (n, n_u)
        Input influence matrix of Q_u = B_u u, Eq. (29).
    """
    B = as_matrix(B_u, "B_u")
    vecs = B.T.nullspace(simplify=True)
    if not vecs:
        return sp.zeros(B.shape[0], 0)
    N = sp.Matrix.hstack(*vecs)
    return N.applyfunc(lambda e: sp.simplify(sp.trigsimp(e)))


def input_null_space_numeric(B_u: np.ndarray, *, rtol: float | None = None) -> np.ndarray:
    """Orthonormal N_u = ker(B_uᵀ) by SVD, shape (n, m_u), Eq. (30).

    Singular values of B_u below ``rtol · σ_max`` (default n·ε) count as zero.

    Parameters
    ----------
    B_u : ndarray, shape (n, n_u)
        Input influence matrix at one state.
    rtol : float, optional
        Relative rank tolerance on the singular values of B_u, in [0, 1).
    """
    B = as_float_array(B_u, "input matrix B_u")
    if B.ndim != 2:
        raise ShapeError(f"input matrix B_u must be 2-D (n, n_u), got shape {B.shape}")
    n = B.shape[0]
    rtol = as_tolerance(rtol, "rtol", default=max(B.shape) * np.finfo(float).eps)
    if B.shape[1] == 0:
        return np.eye(n)
    return sla.null_space(B.T, rcond=rtol)


def underactuation_terms(
    M: np.ndarray, Q_b: np.ndarray, B_u: np.ndarray, *, rtol: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Numeric A_h = N_uᵀ M and b_h = N_uᵀ Q_b of Eq. (35).

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Mass matrix at one state.
    Q_b : ndarray, shape (n,)
        Applied generalized force at that state.
    B_u : ndarray, shape (n, n_u)
        Input influence matrix at that state.
    rtol : float, optional
        Relative rank tolerance of :func:`input_null_space_numeric`.

    Returns
    -------
    A_h : ndarray, shape (m_u, n)
    b_h : ndarray, shape (m_u,)
    """
    N = input_null_space_numeric(B_u, rtol=rtol)
    return N.T @ as_float_array(M, "mass matrix M"), N.T @ as_float_array(Q_b, "force Q_b")


@refuses_text(text=("name",))
def underactuation_constraint(
    M: sp.MatrixBase,
    Q_b: sp.MatrixBase,
    B_u: sp.MatrixBase,
    coords: Coordinates,
    *,
    name: str = "uep",
    null_space: sp.MatrixBase | None = None,
) -> Constraint:
    """The UEP acceleration constraint h = N_uᵀ (M q'' - Q_b) = 0, Eqs. (33)–(35), (75).

    Parameters
    ----------
    M, Q_b, B_u : sympy.Matrix
        Mass matrix, total applied force (physical constraint forces included,
        Eq. (69)) and input influence matrix.
    coords : Coordinates
    name : str
    null_space : sympy.Matrix, optional
        A basis of ker(B_uᵀ) to use instead of :func:`input_null_space`
        (e.g. a scaled one that stays regular where tan θ is not).

    Raises
    ------
    ModelError
        If ``null_space`` does not annihilate B_u (Eq. (31)).
    """
    M, Q_b, B_u = as_matrix(M, "M"), as_matrix(Q_b, "Q_b"), as_matrix(B_u, "B_u")
    check_instance(coords, Coordinates, "coords")
    N = input_null_space(B_u) if null_space is None else as_matrix(null_space, "null_space")
    if null_space is not None:
        check = (N.T * B_u).applyfunc(sp.simplify)
        if any(e != 0 for e in check):
            raise ModelError(f"null_space does not satisfy N_uᵀ B_u = 0 (Eq. 31): N_uᵀ B_u = {check}")
    h = N.T * (M * coords.qdd_vec - Q_b)
    return AccelerationConstraint(h.applyfunc(sp.expand), name=name)


@refuses_text(text=("name",))
def ratio_constraint(
    M: sp.MatrixBase,
    Q_b: sp.MatrixBase,
    B: sp.MatrixBase,
    coords: Coordinates,
    *,
    rows: tuple[int, int],
    column: int,
    name: str = "uep_ratio",
) -> Constraint:
    """UEP constraint by eliminating one input between two equations, Eq. (68).

    When rows i and j of the (transformed) input matrix B have their only
    nonzero entry in ``column`` k, the input v_k is eliminated:
    h = (M_i q'' - Q_b,i) / B_ik - (M_j q'' - Q_b,j) / B_jk.

    Parameters
    ----------
    M : sympy.Matrix, shape (n, n)
        Mass matrix.
    Q_b : sympy.Matrix, shape (n, 1)
        Total applied generalized force (physical constraint forces included, Eq. (69)).
    B : sympy.Matrix, shape (n, n_u)
        The (transformed) input matrix.
    coords : Coordinates
        Coordinates whose accelerations q'' appear in h.
    rows : tuple of int
        The row indices (i, j) of the two equations, 0-based.
    column : int
        Column k of B (the input v_k) to eliminate, 0-based.
    name : str
        Group name of the constraint row.
    """
    B = as_matrix(B, "B")
    check_instance(coords, Coordinates, "coords")
    if not (isinstance(rows, (tuple, list)) and len(rows) == 2):
        raise ModelError(f"rows must be a pair (i, j) of row indices, got {rows!r:.60}")
    i, j = (as_int(r, "rows[]", low=0) for r in rows)
    column = as_int(column, "column", low=0)
    if max(i, j) >= B.shape[0] or column >= B.shape[1]:
        raise ModelError(f"rows {(i, j)} / column {column} are outside B of shape {B.shape}")
    for r in (i, j):
        others = [B[r, c] for c in range(B.shape[1]) if c != column and sp.simplify(B[r, c]) != 0]
        if others:
            raise ModelError(f"row {r} of B has nonzero entries outside column {column}: {others}")
    M, Q = as_matrix(M, "M"), as_matrix(Q_b, "Q_b")
    qdd = coords.qdd_vec
    h = (M[i, :] * qdd)[0] - Q[i]
    k = (M[j, :] * qdd)[0] - Q[j]
    return AccelerationConstraint(sp.expand(h / B[i, column] - k / B[j, column]), name=name)


@dataclass(frozen=True, eq=False)
class InputRecovery:
    """Inputs u with B_u u ≈ Q_t (least squares).

    Attributes
    ----------
    u : ndarray, shape (n_u,)
    residual : float
        ||B_u u - Q_t||.
    relative_residual : float
        residual / ||Q_t|| (0 when Q_t = 0).
    """

    u: np.ndarray
    residual: float
    relative_residual: float


def recover_inputs(B_u: np.ndarray, Q_t: np.ndarray, *, rtol: float = 1e-8, atol: float = 1e-10) -> InputRecovery:
    """Solve B_u u = Q_t for the actuator inputs (Eq. (84)).

    Parameters
    ----------
    B_u : ndarray, shape (n, n_u)
        Input influence matrix at one state.
    Q_t : ndarray, shape (n,)
        Generalized control force the inputs must produce.
    rtol : float
        Relative part of the realizability tolerance (of ||Q_t||).
    atol : float
        Absolute part of the realizability tolerance (units of Q_t).

    Raises
    ------
    UnrealizableTrajectoryError
        If ||B_u u - Q_t|| > atol + rtol ||Q_t||: the actuators cannot produce
        the required generalized force.
    """
    B = as_float_array(B_u, "input matrix B_u")
    Q = as_float_array(Q_t, "control force Q_t").reshape(-1)
    rtol, atol = as_float(rtol, "rtol", low=0.0), as_float(atol, "atol", low=0.0, finite=False)
    if B.ndim != 2 or B.shape[0] != Q.shape[0]:
        raise ShapeError(f"B_u {B.shape} and Q_t {Q.shape} do not agree")
    u, *_ = np.linalg.lstsq(B, Q, rcond=None)
    res = float(np.linalg.norm(B @ u - Q))
    qn = float(np.linalg.norm(Q))
    if res > atol + rtol * qn:
        raise UnrealizableTrajectoryError(
            f"the actuators cannot produce the required generalized force: ||B_u u - Q_t|| = {res:.3e} "
            f"(||Q_t|| = {qn:.3e}); Q_t = {Q}. The prescribed motion is not realizable with these "
            "inputs: add the underactuation constraint (UEP) or prescribe fewer coordinates"
        )
    return InputRecovery(u=u, residual=res, relative_residual=res / qn if qn > 0 else 0.0)
