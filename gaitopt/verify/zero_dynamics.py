"""The restricted Poincaré map on the hybrid zero dynamics, in closed form (one degree of
underactuation, a point-foot walker such as RABBIT).

Westervelt, Grizzle and Koditschek, "Hybrid zero dynamics of planar biped walkers", IEEE TAC 48(1)
2003, Sec. V, and *Feedback Control of Dynamic Bipedal Robot Locomotion* (2007), Sec. 5.4-5.5.
On the zero dynamics Z = {y2 = 0, dy2 = 0} of a single-support domain the configuration is a
function of the phase quantity theta (here the hip's horizontal distance from the stance point,
the quantity the gait's phase variable is built on) and dq = t(theta) dtheta/dt with
t = dq/dtheta. With sigma the angular momentum about the stance point, sigma = kappa(theta) *
dtheta/dt with kappa(theta) = sigma(q(theta), t(theta)), and on flat or sloped ground

    d sigma / dt = -m g (x_com - x_p)       (gravity's moment about the contact point p).

With zeta = sigma^2 / 2 this gives d zeta / d theta = -m g (x_com - x_p) kappa, hence

    zeta^-  = zeta^+  - V_zero,      V_zero = int_{theta+}^{theta-} m g (x_com - x_p) kappa dtheta,

and the impact (plus relabelling) maps sigma^- to sigma^+ = delta_zero sigma^-, delta_zero a
number fixed by the configuration at impact (angular momentum about the impacting foot is
conserved by a point impact). The restricted Poincaré map in zeta^- is therefore affine,

    rho(zeta^-) = delta_zero^2 zeta^- - V_zero,

with the fixed point zeta* = -V_zero / (1 - delta_zero^2) when delta_zero^2 < 1 and
zeta* > 0; its eigenvalue is delta_zero^2. Under the IO-linearising controller, as the output
gain grows, the dominant eigenvalue of the full Poincaré map tends to delta_zero^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.hzd.outputs import DomainOutputs, OutputSpec
from gaitopt.numeric import call


@dataclass
class RestrictedMap:
    delta_zero: float          # sigma^+ / sigma^- (dimensionless)
    V_zero: float              # (kg m^2/s)^2: zeta^+ - zeta^- over the domain
    zeta_fixed: float          # (kg m^2/s)^2, -V_zero / (1 - delta_zero^2)
    kappa_minus: float         # kg m^2: sigma^- per unit dtheta/dt at impact
    theta: np.ndarray          # (N,) m, the grid of the integral, theta+ to theta-
    kappa: np.ndarray          # (N,) kg m^2

    @property
    def eigenvalue(self) -> float:
        return self.delta_zero**2

    @property
    def exists(self) -> bool:
        """A fixed point exists (and is then exponentially stable iff delta_zero^2 < 1)."""
        return self.delta_zero**2 < 1 and self.zeta_fixed > 0

    @property
    def dtheta_minus(self) -> float:
        """dtheta/dt (m/s) at impact on the restricted map's fixed point."""
        return float(np.sqrt(2 * self.zeta_fixed) / abs(self.kappa_minus))


def restricted_poincare_map(model, gait, n_grid: int = 201) -> RestrictedMap:
    """Closed-form restricted Poincaré map of a one-domain, point-foot gait (see module doc)."""
    if len(model.hybrid) != 1 or len(gait.domains) != 1:
        raise ValueError("the closed-form restricted map is for one-domain gaits")
    if abs(float(model.slope) - float(gait.slope)) > 1e-9:
        # the guard is the model's ground: the gait's own ground is what its impact meets
        raise ValueError(f"the gait was designed on a ground of {gait.slope:g} rad, the model "
                         f"stands on {model.slope:g} rad: use a model of the gait's slope "
                         "(gaitopt.verify.trajectory.ramp_model)")
    d = model.hybrid[0]
    c = d.contact
    tr = gait.domains[0]
    n = model.n_q
    if c.angle_link is not None or n - c.n_c - model.n_u != 1:
        raise ValueError("the closed-form restricted map needs one degree of underactuation "
                         f"(n_q - contacts - inputs = {n - c.n_c - model.n_u})")
    outs = DomainOutputs(model, OutputSpec(tuple(tr.outputs), False, tr.phase_point,
                                           tr.stance_point), tr.alpha.shape[1] - 1, d.name)
    alpha, beta = tr.alpha, tr.beta
    q = ca.SX.sym("q", n)
    a_ref = np.atleast_1d(call(c.constraint, tr.q[:, 0]))
    th = ca.SX.sym("th")
    F = ca.vertcat(outs.y2(q, alpha, beta), c.constraint(q) - a_ref, outs.theta(q) - th)
    JF = ca.jacobian(F, q)
    fz = ca.Function("zd", [q, th], [F, JF])
    p_stance = c.point
    Lp = model.angular_momentum_about()
    P = model.point_position(p_stance)
    com = model.com_position
    mass, g = model.spec.total_mass, model.gravity

    def on_z(theta, q0):
        qq = q0.copy()
        for _ in range(50):
            r, J = (np.asarray(v) for v in fz(qq, theta))
            r = r.reshape(-1)
            if np.max(np.abs(r)) < 1e-13:
                break
            qq = qq - np.linalg.solve(J, r)
        J = np.asarray(fz(qq, theta)[1])
        rhs = np.zeros(n)
        rhs[-1] = 1.0
        t = np.linalg.solve(J, rhs)          # dq/dtheta: y2, contact fixed, theta moves
        return qq, t

    # theta- : where the guard is met on Z (near beta_1); theta+ : the phase after the reset
    def guard(theta, q0):
        qz, _ = on_z(theta, q0)
        return float(call(d.guard.function, qz, np.zeros(n), np.zeros(n))), qz

    th_m, qz = float(beta[1]), tr.q[:, -1].copy()
    for _ in range(30):
        g0, qz = guard(th_m, qz)
        if abs(g0) < 1e-13:
            break
        dg = (guard(th_m + 1e-7, qz)[0] - g0) / 1e-7
        th_m -= g0 / dg
    q_plus = np.asarray(call(d.reset.function, qz, np.zeros(n))[0]).reshape(-1)
    th_p = float(call(outs.theta, q_plus))
    thetas = np.linspace(th_p, th_m, n_grid)
    qq = tr.q[:, 0].copy()
    kap, integrand = [], []
    for theta in thetas:
        qq, t = on_z(theta, qq)
        p = np.asarray(call(P, qq)).reshape(-1)
        kap.append(float(call(Lp, qq, t, p)))
        xc = float(np.asarray(call(com, qq)).reshape(-1)[0])
        integrand.append(mass * g * (xc - p[0]) * kap[-1])
    kap = np.array(kap)
    V = float(_simpson(np.array(integrand), thetas))
    # impact at theta- with dtheta/dt = 1: sigma- = kappa(theta-), sigma+ about the new stance
    qm, tm = qq, on_z(thetas[-1], qq)[1]
    qp, dqp = call(d.reset.function, qm, tm)
    pp = np.asarray(call(P, qp)).reshape(-1)
    sigma_plus = float(call(Lp, qp, dqp, pp))
    delta = sigma_plus / kap[-1]
    zeta = -V / (1 - delta**2) if delta**2 != 1 else np.inf
    return RestrictedMap(float(delta), V, float(zeta), float(kap[-1]), thetas, kap)


def _simpson(y: np.ndarray, x: np.ndarray) -> float:
    from scipy.integrate import simpson

    return float(simpson(y, x=x))
