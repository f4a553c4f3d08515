"""The centralised input-output linearising HZD controller, eqs. (21)-(24) of the HZD exoskeleton
paper, for one domain of a gait.

With the domain's constrained dynamics affine in the robot torques, ddq = a(q, dq) + G(q) u
(human torques v held at zero or given by the human's own model), the outputs obey

    dy1/dt  = L_f y1 + L_g y1 u,              y1 = dtheta/dt - v_d         (relative degree one)
    d2y2/dt2 = L_f^2 y2 + L_g L_f y2 u,       y2 = h0(q) - b(s(q), alpha)  (relative degree two)

and the controller solves the decoupling system for u so that dy1/dt = -kbar_p y1 (eq. (23)) and
d2y2/dt2 = -k_d dy2 - 2 k_p y2 (eq. (24)); here k_d = 2 eps and 2 k_p = eps^2 (one gain eps, 1/s).
Optional symmetric torque saturation (N*m) is applied after the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.hzd.outputs import DomainOutputs, OutputSpec


@dataclass(frozen=True)
class Gains:
    eps: float = 20.0          # 1/s: position outputs, eq. (24) with k_d = 2 eps, 2 k_p = eps^2
    kbar_p: float = 10.0       # 1/s: velocity output, eq. (23)
    u_max: float | None = None  # N*m, symmetric saturation of every robot torque


class DomainController:
    """u(q, dq, alpha, beta, v_d) of one domain as a named MX Function ``law``."""

    def __init__(self, model, domain, outputs: list[str], degree: int, velocity: bool,
                 phase_point: str, stance_point: str | None, gains: Gains = Gains()):
        self.model = model
        self.domain = domain
        self.gains = gains
        n, nu = model.n_q, model.n_u
        self.outs = DomainOutputs(model, OutputSpec(tuple(outputs), velocity, phase_point,
                                                    stance_point), degree, domain.name)
        n_y = self.outs.n_y2 + (1 if velocity else 0)
        if n_y != nu:
            raise ValueError(f"domain {domain.name!r}: {n_y} outputs for {nu} robot inputs; the "
                             "decoupling matrix must be square")
        q, dq = ca.MX.sym("q", n), ca.MX.sym("dq", n)
        alpha = ca.MX.sym("alpha", self.outs.n_y2, degree + 1)
        beta = ca.MX.sym("beta", 2)
        vd = ca.MX.sym("v_d")
        tau_h = ca.MX.sym("tau_h", n)       # generalised human torque (B_h v), given
        # constrained dynamics affine in u: one KKT system with the drift and the input columns
        # as right-hand sides gives ddq = a + G u and lam = lam_a + lam_G u
        c = domain.contact
        nc = c.n_c
        M, hb, A = model.mass_matrix(q), model.bias(q, dq), c.A(q)
        K = ca.vertcat(ca.horzcat(M, -A.T), ca.horzcat(A, ca.MX.zeros(nc, nc)))
        rhs = ca.horzcat(ca.vertcat(tau_h - hb, -c.dA_dq(q, dq)),
                         ca.vertcat(ca.DM(model.B), ca.DM.zeros(nc, nu)))
        S = ca.solve(K, rhs, "symbolicqr")
        a, G = S[:n, 0], S[:n, 1:]
        lam_a, lam_G = S[n:, 0], S[n:, 1:]
        y2 = self.outs.y2(q, alpha, beta)
        dy2 = self.outs.dy2(q, dq, alpha, beta)
        # the map ddq -> d2y2 is affine: d2y2 = ddy2(q, dq, 0) + H ddq, H = dy2/dq
        H = ca.jacobian(y2, q)
        f2 = self.outs.ddy2(q, dq, ca.MX.zeros(n), alpha, beta)
        eps = gains.eps
        rows_f = [f2 + H @ a + 2 * eps * dy2 + eps**2 * y2]
        rows_g = [H @ G]
        if velocity:
            th = self.outs.theta(q)
            Ht = ca.jacobian(th, q)
            ft = self.outs.ddtheta(q, dq, ca.MX.zeros(n))
            y1 = self.outs.dtheta(q, dq) - vd
            rows_f.insert(0, ft + Ht @ a + gains.kbar_p * y1)
            rows_g.insert(0, Ht @ G)
        Lf_all = ca.vertcat(*rows_f)
        Lg_all = ca.vertcat(*rows_g)          # the decoupling matrix, eq. (22)
        u_io = -ca.solve(Lg_all, Lf_all, "symbolicqr")
        if gains.u_max is not None:
            u_io = ca.fmin(ca.fmax(u_io, -gains.u_max), gains.u_max)
        self.law = ca.Function(f"u_io_{domain.name}", [q, dq, alpha, beta, vd, tau_h], [u_io],
                               ["q", "dq", "alpha", "beta", "v_d", "tau_h"], ["u"])
        self.decoupling = ca.Function(f"A_{domain.name}", [q, dq, alpha, beta, tau_h], [Lg_all],
                                      ["q", "dq", "alpha", "beta", "tau_h"], ["A"])
        ddq_cl = a + G @ u_io
        lam_cl = lam_a + lam_G @ u_io
        self.closed_loop = ca.Function(
            f"cl_{domain.name}", [q, dq, alpha, beta, vd, tau_h], [ddq_cl, lam_cl, u_io],
            ["q", "dq", "alpha", "beta", "v_d", "tau_h"], ["ddq", "lam", "u"])
