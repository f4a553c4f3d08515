"""CasADi derivatives agree with central finite differences."""

import casadi as ca
import numpy as np

from conftest import project_to_nullspace, random_state
from gaitopt.numeric import call


def fd_jacobian(f, x, eps=1e-3):
    """Five-point central differences: truncation O(eps^4), so a large step keeps round-off of
    ill-conditioned KKT solves (cond ~ 1e4) out of the comparison."""
    f0 = np.atleast_1d(f(x))
    J = np.zeros((f0.size, x.size))
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        d = (-np.atleast_1d(f(x + 2 * e)) + 8 * np.atleast_1d(f(x + e))
             - 8 * np.atleast_1d(f(x - e)) + np.atleast_1d(f(x - 2 * e)))
        J[:, i] = d.ravel() / (12 * eps)
    return J


def jac_function(fun: ca.Function, wrt: int):
    """Jacobian of output 0 of ``fun`` w.r.t. input ``wrt``, as a numeric Function."""
    args = [ca.MX.sym(fun.name_in(i), fun.size_in(i)) for i in range(fun.n_in())]
    out = fun(*args)
    out = out[0] if isinstance(out, (list, tuple)) else out
    return ca.Function("J", args, [ca.jacobian(ca.vec(out), args[wrt])])


def test_point_jacobians_match_finite_differences(model, rng):
    q, _ = random_state(model, rng)
    for name in model.point_names:
        J = call(model.point_jacobian(name), q)
        J_fd = fd_jacobian(lambda x: call(model.point_position(name), x), q)
        np.testing.assert_allclose(J, J_fd, atol=1e-7)


def test_bias_and_constrained_dynamics_derivatives(model, rng):
    q, dq = random_state(model, rng)
    tau = model.B @ rng.uniform(-5, 5, model.n_u)
    Jh = call(jac_function(model.bias, 0), q, dq)
    np.testing.assert_allclose(Jh, fd_jacobian(lambda x: call(model.bias, x, dq), q),
                               atol=1e-5, rtol=1e-6)
    for contact in model.contacts.values():
        dqc = project_to_nullspace(call(contact.A, q), dq)
        for wrt, x0 in ((0, q), (1, dqc)):
            J = call(jac_function(contact.ddq, wrt), q, dqc, tau)
            args = [q, dqc, tau]

            def f(x, wrt=wrt):
                a = list(args)
                a[wrt] = x
                return call(contact.ddq, *a)

            np.testing.assert_allclose(J, fd_jacobian(f, x0), atol=1e-5, rtol=1e-5)


def test_reset_map_derivative(model, rng):
    d = model.hybrid[len(model.hybrid) - 1]
    q, dq = random_state(model, rng)
    dq = project_to_nullspace(call(d.contact.A, q), dq)
    x = np.concatenate([q, dq])
    n = model.n_q

    def reset(xx):
        qp, dqp = call(d.reset.function, xx[:n], xx[n:])
        return np.concatenate([qp, dqp])

    X = ca.MX.sym("x", 2 * n)
    qp, dqp = d.reset.function(X[:n], X[n:])
    J = call(ca.Function("J", [X], [ca.jacobian(ca.vertcat(qp, dqp), X)]), x)
    np.testing.assert_allclose(J, fd_jacobian(reset, x), atol=1e-6, rtol=1e-6)
