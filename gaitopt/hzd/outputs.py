"""Virtual constraints over a state-based phase variable, per domain.

Phase variable (eq. (11)-(12) of the HZD exoskeleton paper): theta(q) is a quantity that increases
monotonically over the domain, here the horizontal position (m) of a hip point in the domain's
world frame, minus that of the domain's stance contact point when there is one. The normalised phase

    s(q, beta) = (theta(q) - beta[0]) / (beta[1] - beta[0]),   beta = (theta at the domain start,
                                                                       theta at the domain end)

runs from 0 to 1. (The paper writes (beta_1, beta_2) = (theta(q_0), theta(q_f)) and divides by
beta_1 - beta_2; gaitopt orders beta so that s increases.)

Outputs: relative-degree-two ``y2 = h0(q) - b(s(q, beta), alpha)`` (eq. (9), (10), (13)), with
``h0`` the selected coordinates (joint angles, base pitch) or absolute link angles; and optionally
the relative-degree-one hip-velocity output ``y1 = dtheta/dt - v_d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from gaitopt.hzd.bezier import bezier, bezier_dds, bezier_ds


@dataclass(frozen=True)
class OutputSpec:
    """What is controlled in one domain."""

    positions: tuple[str, ...]     # coordinate names or "<link>.angle"
    velocity: bool = False         # add the hip-velocity output y1
    hip_point: str = "hip"
    stance_point: str | None = None


class DomainOutputs:
    """Symbolic phase variable and outputs of one domain, as named Functions.

    Functions (alpha is (n_y2, M+1), beta (2,), v_d scalar):
      theta(q) -> theta (m);  s(q, beta) -> s
      h0(q) -> (n_y2,) actual outputs (rad)
      y2(q, alpha, beta) -> (n_y2,);  dy2(q, dq, alpha, beta) -> (n_y2,)
      ddy2(q, dq, ddq, alpha, beta) -> (n_y2,);  dtheta, ddtheta
      y1(q, dq, v_d) -> scalar (m/s), only when ``spec.velocity``
    """

    def __init__(self, model, spec: OutputSpec, degree: int, name: str):
        self.model = model
        self.spec = spec
        self.degree = degree
        self.n_y2 = len(spec.positions)
        q, dq = model.q, model.dq
        kin = model.kin
        rows = []
        for p in spec.positions:
            if p in model.coordinates:
                rows.append(q[model.coordinates.index(p)])
            elif p.endswith(".angle") and p[:-6] in kin.frames:
                rows.append(kin.frames[p[:-6]].angle)
            else:
                raise ValueError(f"unknown output {p!r}: use a coordinate "
                                 f"({', '.join(model.coordinates)}) or '<link>.angle'")
        h0 = ca.vertcat(*rows)
        theta = kin.points[spec.hip_point][0]
        if spec.stance_point is not None:
            theta = theta - kin.points[spec.stance_point][0]
        alpha = ca.SX.sym("alpha", self.n_y2, degree + 1)
        beta = ca.SX.sym("beta", 2)
        vd = ca.SX.sym("v_d")
        s = (theta - beta[0]) / (beta[1] - beta[0])
        y2 = h0 - bezier(alpha, s)
        # h0 is linear in q (coordinates and sums of them), so H0 is constant
        H0 = ca.jacobian(h0, q)
        Jth = ca.jacobian(theta, q)
        dtheta = Jth @ dq
        span = beta[1] - beta[0]
        ds = dtheta / span
        dy2 = H0 @ dq - bezier_ds(alpha, s) * ds
        ddq = ca.SX.sym("ddq", model.n_q)
        ddtheta = Jth @ ddq + ca.jacobian(dtheta, q) @ dq
        dds = ddtheta / span
        ddy2 = H0 @ ddq - bezier_dds(alpha, s) * ds**2 - bezier_ds(alpha, s) * dds
        self.theta = ca.Function(f"theta_{name}", [q], [theta], ["q"], ["theta"])
        self.dtheta = ca.Function(f"dtheta_{name}", [q, dq], [dtheta], ["q", "dq"], ["dtheta"])
        self.s = ca.Function(f"s_{name}", [q, beta], [s], ["q", "beta"], ["s"])
        self.h0 = ca.Function(f"h0_{name}", [q], [h0], ["q"], ["h0"])
        self.y2 = ca.Function(f"y2_{name}", [q, alpha, beta], [y2], ["q", "alpha", "beta"], ["y2"])
        self.dy2 = ca.Function(f"dy2_{name}", [q, dq, alpha, beta], [dy2],
                               ["q", "dq", "alpha", "beta"], ["dy2"])
        self.ddy2 = ca.Function(f"ddy2_{name}", [q, dq, ddq, alpha, beta], [ddy2],
                                ["q", "dq", "ddq", "alpha", "beta"], ["ddy2"])
        self.ddtheta = ca.Function(f"ddtheta_{name}", [q, dq, ddq], [ddtheta],
                                   ["q", "dq", "ddq"], ["ddtheta"])
        # the same outputs with the phase and its time derivatives as arguments (the NLP's
        # lifted phase: s, ds/dt, d2s/dt2 are node variables, so alpha meets only them)
        sv, sdv, sddv = ca.SX.sym("s"), ca.SX.sym("ds"), ca.SX.sym("dds")
        y2l = h0 - bezier(alpha, sv)
        dy2l = H0 @ dq - bezier_ds(alpha, sv) * sdv
        ddy2l = H0 @ ddq - bezier_dds(alpha, sv) * sdv**2 - bezier_ds(alpha, sv) * sddv
        self.outputs_of_phase = ca.Function(
            f"y2_phase_{name}", [q, dq, ddq, alpha, sv, sdv, sddv], [y2l, dy2l, ddy2l],
            ["q", "dq", "ddq", "alpha", "s", "ds", "dds"], ["y2", "dy2", "ddy2"])
        # desired outputs and their phase derivative, used by the controllers and plots
        sv = ca.SX.sym("s")
        self.desired = ca.Function(f"yd_{name}", [alpha, sv], [bezier(alpha, sv),
                                                               bezier_ds(alpha, sv)],
                                   ["alpha", "s"], ["yd", "dyd_ds"])
        if spec.velocity:
            y1 = dtheta - vd
            self.y1 = ca.Function(f"y1_{name}", [q, dq, vd], [y1], ["q", "dq", "v_d"], ["y1"])
        else:
            self.y1 = None
