import casadi as ca
import numpy as np

from gaitopt.hzd.bezier import bezier, bezier_dds, bezier_ds, derivative_coefficients


def test_end_values_and_end_slopes(rng):
    alpha = rng.normal(size=(3, 6))
    np.testing.assert_allclose(bezier(alpha, 0.0), alpha[:, 0])
    np.testing.assert_allclose(bezier(alpha, 1.0), alpha[:, -1])
    M = alpha.shape[1] - 1
    np.testing.assert_allclose(bezier_ds(alpha, 0.0), M * (alpha[:, 1] - alpha[:, 0]))
    np.testing.assert_allclose(bezier_ds(alpha, 1.0), M * (alpha[:, -1] - alpha[:, -2]))


def test_derivatives_match_finite_differences(rng):
    alpha = rng.normal(size=(2, 7))
    for s in (0.1, 0.45, 0.9):
        e = 1e-6
        fd = (bezier(alpha, s + e) - bezier(alpha, s - e)) / (2 * e)
        np.testing.assert_allclose(bezier_ds(alpha, s), fd, atol=1e-7)
        fd2 = (bezier_ds(alpha, s + e) - bezier_ds(alpha, s - e)) / (2 * e)
        np.testing.assert_allclose(bezier_dds(alpha, s), fd2, atol=1e-6)


def test_numeric_and_symbolic_agree(rng):
    alpha = rng.normal(size=(4, 5))
    A = ca.SX.sym("a", 4, 5)
    s = ca.SX.sym("s")
    f = ca.Function("b", [A, s], [bezier(A, s), bezier_ds(A, s), bezier_dds(A, s)])
    for sv in (0.0, 0.3, 1.0):
        out = [np.array(o).ravel() for o in f(alpha, sv)]
        np.testing.assert_allclose(out[0], bezier(alpha, sv), atol=1e-13)
        np.testing.assert_allclose(out[1], bezier_ds(alpha, sv), atol=1e-12)
        np.testing.assert_allclose(out[2], bezier_dds(alpha, sv), atol=1e-11)


def test_constant_and_linear_polynomials():
    alpha = np.full((1, 5), 0.7)
    assert np.allclose(bezier(alpha, 0.37), 0.7)
    assert np.allclose(bezier_ds(alpha, 0.37), 0.0)
    lin = np.linspace(0, 1, 6)[None, :]   # equally spaced coefficients: b(s) = s
    assert np.allclose(bezier(lin, 0.37), 0.37)
    assert derivative_coefficients(lin).shape == (1, 5)
