"""Batched evaluation of CasADi Functions over many states, returned as numpy arrays.

The numpy accessors of :class:`ospnn.symbolic.model.SymbolicModel` evaluate one state at a time and
refuse near-singular poses; the analyses evaluate thousands of states, some of them on purpose
close to a singularity, so they call the Functions directly through ``Function.map``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def batch(function: ca.Function, *args: np.ndarray) -> np.ndarray:
    """Evaluate ``function`` at N points.

    Parameters
    ----------
    function : casadi.Function
        A Function with vector inputs and one (first) matrix or vector output of shape (r, c).
    *args : ndarray, each of shape (N, n_i)
        One row per point for every input.

    Returns
    -------
    ndarray
        Shape (N, r) for a column output (c == 1), else (N, r, c).
    """
    arrays = [np.atleast_2d(np.asarray(a, dtype=float)) for a in args]
    count = arrays[0].shape[0]
    if count == 0:
        raise ValueError("batch: no points to evaluate")
    out = np.array(function.map(count)(*[a.T for a in arrays])[0] if function.n_out() > 1
                   else function.map(count)(*[a.T for a in arrays]), dtype=float)
    rows, cols = function.size1_out(0), function.size2_out(0)
    if cols == 1:
        return out.T.reshape(count, rows)
    return out.reshape(rows, count, cols).transpose(1, 0, 2)


def jacobian_singular_values(model, q: np.ndarray) -> np.ndarray:
    """Singular values of the geometric Jacobian at each configuration, shape (N, 6), descending."""
    J = batch(model.functions["J"], q)
    return np.linalg.svd(J, compute_uv=False)
