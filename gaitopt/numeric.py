"""The one helper that turns CasADi results into numpy arrays (numeric layers use only this)."""

from __future__ import annotations

import casadi as ca
import numpy as np


def to_numpy(value) -> np.ndarray:
    """DM / sequence / scalar -> numpy float array; a column or row vector becomes 1-D and a 1x1
    matrix a 0-d array (so ``float()`` works on scalar outputs)."""
    if isinstance(value, (ca.DM, ca.SX, ca.MX)):
        arr = np.array(ca.DM(value), dtype=float)
    else:
        arr = np.asarray(value, dtype=float)
    if arr.shape == (1, 1):
        return arr.reshape(())
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    return arr


def call(fun: ca.Function, *args) -> tuple[np.ndarray, ...] | np.ndarray:
    """Evaluate ``fun`` numerically; return one numpy array or a tuple of them."""
    out = fun(*args)
    if isinstance(out, (tuple, list)):
        return tuple(to_numpy(o) for o in out)
    return to_numpy(out)
