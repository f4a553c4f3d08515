"""The hybrid flow layer against closed-form return maps: a rimless wheel and a linear system."""

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from gaitopt.verify.flow import FlowDomain, HybridFlow

G_OVER_L = 9.81 / 1.0


def _rimless_wheel(alpha, gamma):
    """theta from the vertical, omega = dtheta/dt; impact when theta = gamma + alpha; the next
    spoke takes over at gamma - alpha with omega+ = cos(2 alpha) omega-."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    rhs = ca.Function("f", [x, p], [ca.vertcat(x[1], G_OVER_L * ca.sin(x[0]))])
    ev = ca.Function("e", [x, p], [ca.vertcat(gamma + alpha - x[0], x[1])])  # guard; omega > 0
    reset = ca.Function("r", [x], [ca.vertcat(x[0] - 2 * alpha, ca.cos(2 * alpha) * x[1])])
    return FlowDomain("spoke", rhs, ev, reset, ["impact", "rolls back"])


@pytest.mark.parametrize("alpha,gamma", [(0.3, 0.08), (0.4, 0.15)])
def test_rimless_wheel_fixed_point_and_eigenvalue(alpha, gamma):
    flow = HybridFlow([_rimless_wheel(alpha, gamma)], 2, [1], h=1e-3)
    integ = flow.integrators[0]
    c2 = np.cos(2 * alpha) ** 2
    w_star = np.sqrt(4 * G_OVER_L * np.sin(alpha) * np.sin(gamma) / (1 - c2))   # closed form
    T = np.array([[0.0], [1.0]])            # the section theta = gamma + alpha, chart omega

    def P(w):
        xp, DR = integ.reset(np.array([gamma + alpha, w]), jacobian=True)
        run = flow.step(xp, [[0.0]], [10.0], variational=True)
        assert run.ok
        return run.x_minus[1], float((run.jacobian @ DR @ T)[1, 0])

    w = 1.3 * w_star
    for _ in range(8):                      # Newton on P(w) - w with the variational slope
        Pw, dP = P(w)
        w -= (Pw - w) / (dP - 1)
    Pw, dP = P(w)
    assert abs(Pw - w) < 1e-10
    assert w == pytest.approx(w_star, rel=1e-8)
    assert dP == pytest.approx(c2, rel=1e-7)
    # central differences of the same map agree with the variational slope
    fd = (P(w + 1e-6)[0] - P(w - 1e-6)[0]) / 2e-6
    assert fd == pytest.approx(dP, rel=1e-6)


def test_linear_hybrid_system_has_the_eigenvalues_of_expm_AT_R():
    A = np.array([[-0.3, 1.2], [-0.8, -0.1]])
    R = np.array([[0.9, 0.3], [-0.2, 0.7]])
    Tp = 0.8
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 1)   # (clock, z1, z2)
    rhs = ca.Function("f", [x, p], [ca.vertcat(1.0, ca.DM(A) @ x[1:])])
    ev = ca.Function("e", [x, p], [Tp - x[0]])
    reset = ca.Function("r", [x], [ca.vertcat(0.0, ca.DM(R) @ x[1:])])
    flow = HybridFlow([FlowDomain("lin", rhs, ev, reset, ["clock"])], 3, [1], h=1e-3)
    xm = np.array([Tp, 0.4, -0.2])
    xp, DR = flow.integrators[0].reset(xm, jacobian=True)
    run = flow.step(xp, [[0.0]], [5.0], variational=True)
    J = (run.jacobian @ DR)[1:, 1:]
    want = expm(A * Tp) @ R
    assert np.max(np.abs(J - want)) < 1e-10
    assert np.allclose(np.sort_complex(np.linalg.eigvals(J)),
                       np.sort_complex(np.linalg.eigvals(want)), atol=1e-10)
    assert run.domains[0].t_event == pytest.approx(Tp, abs=1e-12)


def test_a_non_guard_event_ends_the_run():
    flow = HybridFlow([_rimless_wheel(0.3, 0.0)], 2, [1], h=1e-3)
    # too slow to vault over the spoke on flat ground: it rolls back (omega crosses zero)
    run = flow.step(np.array([-0.3, 0.5]), [[0.0]], [10.0])
    assert not run.ok and run.event == 1


@pytest.mark.parametrize("h0", [-3e-6, 0.0, 3e-6])
def test_a_guard_starting_at_zero_counts_only_after_a_lift_off(h0):
    """A foot of height h (x = (h, dh/dt), constant acceleration) whose guard h starts at zero
    within the gaits' rounding: going up and coming down is a touchdown at the closed-form time
    whatever the sign of the rounding; going down from the start is no touchdown but the
    domain's own event 'below the ground' (h + 2 mm), at its closed-form time."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    rhs = ca.Function("f", [x, p], [ca.vertcat(x[1], -2.0)])
    ev = ca.Function("e", [x, p], [ca.vertcat(x[0], x[0] + 2e-3)])
    reset = ca.Function("r", [x], [x])
    flow = HybridFlow([FlowDomain("swing", rhs, ev, reset, ["touchdown", "in the ground"])],
                      2, [1], h=1e-3)
    up = flow.step(np.array([h0, 0.5]), [[0.0]], [5.0])
    assert up.ok
    t_up = (0.5 + np.sqrt(0.25 + 4 * h0)) / 2.0          # h0 + 0.5 t - t^2 = 0
    assert up.domains[0].t_event == pytest.approx(t_up, abs=1e-9)
    down = flow.step(np.array([h0, -0.1]), [[0.0]], [5.0])
    assert not down.ok and down.event == 1
    t_down = (-0.1 + np.sqrt(0.01 + 4 * (h0 + 2e-3))) / 2.0
    assert down.domains[0].t_event == pytest.approx(t_down, abs=1e-9)
