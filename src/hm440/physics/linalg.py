"""Small dense linear algebra in pure Python (the FMUs need no numpy)."""
from __future__ import annotations


class SingularMatrix(ValueError):
    """The matrix has no inverse (a redundant constraint set)."""


def inverse(a, tol: float = 1e-12):
    """Inverse of a square matrix (list of rows) by Gauss-Jordan elimination
    with partial pivoting.  Raises SingularMatrix when a pivot is below
    ``tol`` times the largest entry."""
    n = len(a)
    scale = max((abs(x) for row in a for x in row), default=0.0) or 1.0
    m = [list(map(float, row)) + [1.0 if i == j else 0.0 for j in range(n)]
         for i, row in enumerate(a)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if abs(m[piv][col]) <= tol * scale:
            raise SingularMatrix("matrix is singular")
        m[col], m[piv] = m[piv], m[col]
        p = m[col][col]
        row_c = [x / p for x in m[col]]
        m[col] = row_c
        for r in range(n):
            if r != col:
                f = m[r][col]
                if f != 0.0:
                    row_r = m[r]
                    m[r] = [x - f * y for x, y in zip(row_r, row_c)]
    return [row[n:] for row in m]


def matvec(a, v):
    """Matrix-vector product."""
    return [sum(x * y for x, y in zip(row, v)) for row in a]
