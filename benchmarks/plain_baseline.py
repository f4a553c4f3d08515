"""A plain CasADi transcription of the rabbit gait problem, written the usual way.

This is the baseline the gaitopt benchmark measures against in the same run: explicit dynamics
(ddq = M^-1 (B u + A^T lam - h) by a symbolic linear solve of the KKT system), SX, one ``nlpsol``
with the step time as a parameter, Python lists of variables and bounds, and a naive cold start per
speed (linear interpolation between two hand-made postures). Same model, grid (Hermite-Simpson,
25 intervals), cost (int |u|^2 dt), step length (0.4 m) and speeds as ``configs/runs/rabbit.yaml``.
It has no virtual constraints, no checks and writes no file.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np


def build_plain(model, n_intervals=25, step_length=0.4):
    n = model.n_q
    c = model.contacts["point_foot"]
    imp = model.contacts["swing_point_foot"]
    q, dq, u = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("u", model.n_u)
    M = model.mass_matrix(q)
    h = model.bias(q, dq)
    A = c.A(q)
    K = ca.vertcat(ca.horzcat(M, -A.T), ca.horzcat(A, ca.SX.zeros(2, 2)))
    sol = ca.solve(K, ca.vertcat(ca.DM(model.B) @ u - h, -c.dA_dq(q, dq)))
    f = ca.Function("f", [q, dq, u], [sol[:n], sol[n:]])
    T = ca.SX.sym("T")
    w, lbw, ubw = [], [], []
    g, lbg, ubg = [], [], []
    Xs, Us = [], []
    nodes = 2 * n_intervals + 1
    lim = model.joint_limits
    for k in range(nodes):
        xk = ca.SX.sym(f"x{k}", 2 * n)
        uk = ca.SX.sym(f"u{k}", model.n_u)
        w += [xk, uk]
        lbw += [-10, -10, -np.pi] + list(lim[:, 0]) + [-15] * n + [-150] * model.n_u
        ubw += [10, 10, np.pi] + list(lim[:, 1]) + [15] * n + [150] * model.n_u
        Xs.append(xk)
        Us.append(uk)
    hstep = T / n_intervals
    J = 0
    F = []
    for k in range(nodes):
        ddq, lam = f(Xs[k][:n], Xs[k][n:], Us[k])
        F.append(ca.vertcat(Xs[k][n:], ddq))
        g.append(lam[1])
        lbg.append(10.0)
        ubg.append(np.inf)
    for i in range(n_intervals):
        a, m_, b = 2 * i, 2 * i + 1, 2 * i + 2
        g.append(Xs[m_] - 0.5 * (Xs[a] + Xs[b]) - hstep / 8 * (F[a] - F[b]))
        g.append(Xs[b] - Xs[a] - hstep / 6 * (F[a] + 4 * F[m_] + F[b]))
        lbg += [0.0] * (4 * n)
        ubg += [0.0] * (4 * n)
        J += hstep / 6 * (ca.sumsqr(Us[a]) + 4 * ca.sumsqr(Us[m_]) + ca.sumsqr(Us[b]))
    qe, dqe = Xs[-1][:n], Xs[-1][n:]
    sw = model.point_position("swing_foot")(qe)
    g += [sw[0] - step_length, sw[1]]
    lbg += [0.0, 0.0]
    ubg += [0.0, 0.0]
    dqp = model.hybrid[0].reset.impact_map  # MX: rebuild the impact map symbolically
    Mi = model.mass_matrix(qe)
    Ai = imp.A(qe)
    Ki = ca.vertcat(ca.horzcat(Mi, -Ai.T), ca.horzcat(Ai, ca.SX.zeros(2, 2)))
    dq_plus = ca.solve(Ki, ca.vertcat(Mi @ dqe, ca.SX.zeros(2, 1)))[:n]
    qp, dqp = model.relabel(qe, dq_plus)
    qp, dqp = model.reframe("stance_foot")(qp, dqp)
    g.append(Xs[0] - ca.vertcat(qp, dqp))
    lbg += [0.0] * (2 * n)
    ubg += [0.0] * (2 * n)
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": T}
    solver = ca.nlpsol("plain", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                                "ipopt.sb": "yes", "ipopt.max_iter": 500})
    return solver, np.array(lbw), np.array(ubw), np.array(lbg), np.array(ubg), nodes


def naive_guess(model, nodes, T, step_length=0.4):
    n = model.n_q
    L = step_length
    # two hand-made postures: legs spread symmetrically, torso upright
    th = np.arcsin(L / 2 / 0.8)
    q_start = np.array([0.0, 0.0, 0.0, th, 0.0, -th, 0.0])
    q_end = np.array([0.0, 0.0, 0.0, -th, 0.0, th, 0.0])
    for qq in (q_start, q_end):
        foot = np.array(model.point_position("stance_foot")(qq)).reshape(-1)
        qq[:2] -= foot
    xs = []
    for k in range(nodes):
        s = k / (nodes - 1)
        qk = (1 - s) * q_start + s * q_end
        dqk = (q_end - q_start) / T
        xs += list(qk) + list(dqk) + [0.0] * model.n_u
    return np.array(xs)


def solve_plain(model, speeds, step_length=0.4):
    """Build once, then cold-solve each speed; returns (build_s, [(speed, status, iters, s)])."""
    t0 = time.perf_counter()
    solver, lbw, ubw, lbg, ubg, nodes = build_plain(model, step_length=step_length)
    build = time.perf_counter() - t0
    out = []
    for v in speeds:
        T = step_length / v
        x0 = naive_guess(model, nodes, T, step_length)
        t0 = time.perf_counter()
        solver(x0=x0, p=T, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        dt = time.perf_counter() - t0
        st = solver.stats()
        out.append((v, st["return_status"], st["iter_count"], dt))
    return build, out
