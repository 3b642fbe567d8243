"""The discrete algebraic Riccati equation, with numpy alone.

``P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q``, solved by the structured doubling
algorithm (E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm for
discrete-time algebraic Riccati equations", Linear Algebra Appl. 396, 2005), which converges
quadratically to the stabilising solution.

Numpy alone, not ``scipy.linalg.solve_discrete_are``: the terminal weight would be SciPy's
only use, and it keeps a second OpenBLAS out of every process that loads the NMPC FMU
(docs/design.md).
"""

from __future__ import annotations

import numpy as np


def solve_dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, max_iterations: int = 100) -> np.ndarray:
    """The stabilising solution ``P`` of the discrete algebraic Riccati equation.

    Parameters
    ----------
    a, b : numpy.ndarray
        The discrete system ``x+ = A x + B u`` (n x n, n x m).
    q, r : numpy.ndarray
        State weight (n x n, symmetric positive semidefinite) and input weight (m x m,
        symmetric positive definite).
    max_iterations : int
        Doubling steps allowed; each doubles the horizon the iterate has summed over.

    Raises
    ------
    numpy.linalg.LinAlgError
        The iteration did not converge or met a singular matrix (no stabilising solution).

    """
    n = a.shape[0]
    eye = np.eye(n)
    a_k = np.asarray(a, dtype=float)
    g_k = b @ np.linalg.solve(r, b.T)
    h_k = np.asarray(q, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging iterate is detected below
        for _ in range(max_iterations):
            w = eye + g_k @ h_k
            v1 = np.linalg.solve(w, a_k)
            v2 = np.linalg.solve(w, g_k)
            h_next = h_k + v1.T @ h_k @ a_k
            g_k = g_k + a_k @ v2 @ a_k.T
            a_k = a_k @ v1
            if not np.all(np.isfinite(h_next)):
                break
            converged = np.abs(h_next - h_k).max() <= 1e-14 * max(1.0, np.abs(h_next).max())
            h_k = h_next
            if converged:
                return 0.5 * (h_k + h_k.T)
    raise np.linalg.LinAlgError("the Riccati doubling did not converge: no stabilising solution")
