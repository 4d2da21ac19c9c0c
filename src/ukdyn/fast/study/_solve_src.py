"""Small dense solves that every generated study-plant module carries (its text is copied there).

Written here as ordinary Python (``_jit`` is the identity), so that it is linted and can be
tested alone; :func:`source` gives the text that the generator puts into the module unchanged
(under numba's ``_jit`` there).
"""

import inspect

__all__ = ["source"]


def _jit(f):
    return f


@_jit
def _gauss_solve(a, b, m):
    """Solve a x = b in place (b becomes x) by Gaussian elimination with partial pivoting; a, b are
    overwritten.  Returns False for an exactly singular pivot."""
    for c in range(m):
        piv = c
        big = abs(a[c, c])
        for r in range(c + 1, m):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                piv = r
        if big == 0.0:
            return False
        if piv != c:
            for j in range(m):
                tmp = a[c, j]
                a[c, j] = a[piv, j]
                a[piv, j] = tmp
            tmp = b[c]
            b[c] = b[piv]
            b[piv] = tmp
        d = a[c, c]
        for r in range(c + 1, m):
            f = a[r, c] / d
            if f != 0.0:
                for j in range(c + 1, m):
                    a[r, j] -= f * a[c, j]
                b[r] -= f * b[c]
    for c in range(m - 1, -1, -1):
        s = b[c]
        for j in range(c + 1, m):
            s -= a[c, j] * b[j]
        b[c] = s / a[c, c]
    return True


def source() -> str:
    """The text of :func:`_gauss_solve` for the generated module (with its ``@_jit`` decorator)."""
    return "\n" + inspect.getsource(_gauss_solve)
