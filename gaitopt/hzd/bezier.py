"""Bézier polynomials of eq. (13) of the HZD exoskeleton paper.

    b(s, alpha) = sum_{k=0}^{M} alpha[:, k] * C(M, k) s^k (1 - s)^(M - k),   s in [0, 1]

``alpha`` has shape ``(n_outputs, M + 1)``; every function works on floats, numpy arrays and CasADi
SX/MX symbols alike (same code path), so the NLP and the numeric layers share one implementation.
Identities: b(0) = alpha[:, 0], b(1) = alpha[:, M], db/ds(0) = M (alpha[:, 1] - alpha[:, 0]).
"""

from __future__ import annotations

from math import comb

import casadi as ca
import numpy as np


def _is_symbolic(*xs) -> bool:
    return any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in xs)


def bernstein(s, degree: int):
    """The degree+1 Bernstein basis values at scalar ``s`` (list)."""
    return [comb(degree, k) * s**k * (1 - s) ** (degree - k) for k in range(degree + 1)]


def bezier(alpha, s):
    """b(s, alpha): (n_outputs,) for scalar s. ``alpha`` (n_outputs, M+1)."""
    degree = alpha.shape[1] - 1
    basis = bernstein(s, degree)
    if _is_symbolic(alpha, s):
        return sum(alpha[:, k] * basis[k] for k in range(degree + 1))
    alpha = np.asarray(alpha, float)
    return sum(alpha[:, k] * basis[k] for k in range(degree + 1))


def derivative_coefficients(alpha):
    """Coefficients (n_outputs, M) of db/ds, itself a Bézier polynomial of degree M - 1."""
    degree = alpha.shape[1] - 1
    if degree == 0:
        return alpha[:, :1] * 0
    return degree * (alpha[:, 1:] - alpha[:, :-1])


def bezier_ds(alpha, s):
    """db/ds (n_outputs,) at scalar s."""
    return bezier(derivative_coefficients(alpha), s)


def bezier_dds(alpha, s):
    """d^2 b / ds^2 (n_outputs,) at scalar s."""
    return bezier(derivative_coefficients(derivative_coefficients(alpha)), s)


def bezier_samples(alpha, s_values) -> np.ndarray:
    """Numeric b at many s: (n_outputs, len(s_values))."""
    alpha = np.asarray(alpha, float)
    return np.column_stack([bezier(alpha, float(s)) for s in np.atleast_1d(s_values)])
