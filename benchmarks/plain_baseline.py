"""Plain CasADi transcriptions of the rabbit gait problem, written the usual way.

These are the baselines the gaitopt benchmark measures against in the same run: explicit dynamics
by a symbolic linear solve, SX, one ``nlpsol`` with the step time as a parameter, Python lists of
variables and bounds, and a naive cold start per speed (linear interpolation between two hand-made
postures). Same model, grid (Hermite-Simpson, 25 intervals), cost (int |u|^2 dt), step length and
speeds as ``configs/runs/rabbit.yaml``. They have no virtual constraints, no checks and write no
file. Two coordinate choices (``coordinates``):

* ``"pinned"`` -- the textbook single-support model: the five angles q_r = (torso pitch, four
  joints) with the stance foot pinned at the origin, ddq_r = M_r^-1 (B_r u - h_r) (5 x 5 solve),
  M_r = J^T M J and h_r = J^T (h + M dJ dq_r) from the floating-base model through
  q = (-p_foot(q_r), q_r); the stance foot's ground force from the base rows. This is the
  script the issue's speed targets were set against ("explicit dynamics q'' = M^-1 (B u - h)
  via a symbolic solve", measured there at build ~1.4 s and ~0.17 s per cold gait).
* ``"floating"`` -- all seven coordinates with the foot held by the 9 x 9 KKT system
  ddq, lam = KKT^-1 (B u - h, -dA dq): heavier (its Hessian dominates its solve).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np


def build_plain(model, n_intervals=25, step_length=0.4, coordinates="floating"):
    """The plain NLP in ``coordinates`` ("pinned" or "floating", see the module docstring):
    returns (solver, lbx, ubx, lbg, ubg, n_nodes); its parameter is the step time T (s)."""
    n = model.n_q
    lim = model.joint_limits
    if coordinates == "pinned":
        f, to_full = pinned_dynamics(model)
        nq = n - 2
        q_lb, q_ub = [-np.pi] + list(lim[:, 0]), [np.pi] + list(lim[:, 1])

        def start_of(qp, dqp):           # the post-impact state in the pinned coordinates
            return ca.vertcat(qp[2:], dqp[2:])
    elif coordinates == "floating":
        f, to_full = floating_dynamics(model), None
        nq = n
        q_lb, q_ub = [-10, -10, -np.pi] + list(lim[:, 0]), [10, 10, np.pi] + list(lim[:, 1])

        def start_of(qp, dqp):
            return ca.vertcat(qp, dqp)
    else:
        raise ValueError(f"coordinates must be 'pinned' or 'floating', not {coordinates!r}")
    T = ca.SX.sym("T")
    w, lbw, ubw = [], [], []
    g, lbg, ubg = [], [], []
    Xs, Us = [], []
    nodes = 2 * n_intervals + 1
    for k in range(nodes):
        xk = ca.SX.sym(f"x{k}", 2 * nq)
        uk = ca.SX.sym(f"u{k}", model.n_u)
        w += [xk, uk]
        lbw += q_lb + [-15] * nq + [-150] * model.n_u
        ubw += q_ub + [15] * nq + [150] * model.n_u
        Xs.append(xk)
        Us.append(uk)
    hstep = T / n_intervals
    J = 0
    F = []
    for k in range(nodes):
        ddq, lam = f(Xs[k][:nq], Xs[k][nq:], Us[k])
        F.append(ca.vertcat(Xs[k][nq:], ddq))
        g.append(lam[1])
        lbg.append(10.0)
        ubg.append(np.inf)
    for i in range(n_intervals):
        a, m_, b = 2 * i, 2 * i + 1, 2 * i + 2
        g += hermite_simpson_defects(Xs[a], Xs[m_], Xs[b], F[a], F[m_], F[b], hstep)
        lbg += [0.0] * (4 * nq)
        ubg += [0.0] * (4 * nq)
        J += hstep / 6 * (ca.sumsqr(Us[a]) + 4 * ca.sumsqr(Us[m_]) + ca.sumsqr(Us[b]))
    qe, dqe = Xs[-1][:nq], Xs[-1][nq:]
    if to_full is not None:
        qe, dqe = to_full(qe, dqe)
    sw = model.point_position("swing_foot")(qe)
    g += [sw[0] - step_length, sw[1]]
    lbg += [0.0, 0.0]
    ubg += [0.0, 0.0]
    g.append(Xs[0] - start_of(*impact_map(model, qe, dqe)))
    lbg += [0.0] * (2 * nq)
    ubg += [0.0] * (2 * nq)
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": T}
    solver = ca.nlpsol(f"plain_{coordinates}", "ipopt", nlp,
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.max_iter": 500})
    return solver, np.array(lbw), np.array(ubw), np.array(lbg), np.array(ubg), nodes


def hermite_simpson_defects(xa, xm, xb, fa, fm, fb, h):
    """The two Hermite-Simpson defects of one interval of length h (s), states x and their time
    derivatives f at its start, midpoint and end: the midpoint interpolation
    x_m - (x_a + x_b)/2 - h/8 (f_a - f_b) and Simpson's rule x_b - x_a - h/6 (f_a + 4 f_m + f_b)."""
    return [xm - 0.5 * (xa + xb) - h / 8 * (fa - fb), xb - xa - h / 6 * (fa + 4 * fm + fb)]


def impact_map(model, qe, dqe):
    """The swing foot's plastic impact, the legs' relabelling and the frame moved to the new
    stance foot: ``(q^+, dq^+)`` (7,) from the pre-impact (q^-, dq^-) (7,) in the floating
    coordinates, dq^+ from [M -A^T; A 0] [dq^+; impulse] = [M dq^-; 0]."""
    n = model.n_q
    M, A = model.mass_matrix(qe), model.contacts["swing_point_foot"].A(qe)
    K = ca.vertcat(ca.horzcat(M, -A.T), ca.horzcat(A, ca.SX.zeros(A.shape[0], A.shape[0])))
    dq_plus = ca.solve(K, ca.vertcat(M @ dqe, ca.SX.zeros(A.shape[0], 1)))[:n]
    qp, dqp = model.relabel(qe, dq_plus)
    return model.reframe("stance_foot")(qp, dqp)


def floating_dynamics(model):
    """The floating-base rabbit with the stance foot held: ``f(q, dq, u) -> (ddq, lam)`` (7,),
    (2,) from one symbolic solve of the 9 x 9 KKT system
    [M -A^T; A 0] [ddq; lam] = [B u - h; -dA dq]."""
    n = model.n_q
    c = model.contacts["point_foot"]
    q, dq, u = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("u", model.n_u)
    M = model.mass_matrix(q)
    h = model.bias(q, dq)
    A = c.A(q)
    K = ca.vertcat(ca.horzcat(M, -A.T), ca.horzcat(A, ca.SX.zeros(2, 2)))
    sol = ca.solve(K, ca.vertcat(ca.DM(model.B) @ u - h, -c.dA_dq(q, dq)))
    return ca.Function("f", [q, dq, u], [sol[:n], sol[n:]])


def pinned_dynamics(model):
    """The pinned-foot model of the floating-base rabbit: Functions
    ``f(q_r, dq_r, u) -> (ddq_r, lam)`` -- q_r (5,) rad (torso pitch, four joints), dq_r rad/s,
    u (4,) N*m, ddq_r rad/s^2, lam (2,) N the ground force on the stance foot (as the floating
    model's KKT system defines it) -- and ``to_full(q_r, dq_r) -> (q, dq)`` (7,) with the stance
    foot at the origin. M_r ddq_r = J^T (B u - h - M dJ dq_r), M_r = J^T M J, J = dq/dq_r."""
    nr = model.n_q - 2
    qr, dqr, u = ca.SX.sym("q", nr), ca.SX.sym("dq", nr), ca.SX.sym("u", model.n_u)
    foot = model.point_position("stance_foot")
    q_full = ca.vertcat(-foot(ca.vertcat(0, 0, qr)), qr)      # stance foot at the origin
    J = ca.jacobian(q_full, qr)                               # (n, nr)
    dq_full = J @ dqr
    dJdq = ca.jtimes(dq_full, qr, dqr)                        # dJ/dt dq_r
    M = model.mass_matrix(q_full)
    h = model.bias(q_full, dq_full)
    B = ca.DM(model.B)
    ddqr = ca.solve(J.T @ M @ J, J.T @ (B @ u - h - M @ dJdq))
    lam = (M @ (J @ ddqr + dJdq) + h - B @ u)[:2]             # the base rows: the foot's force
    return (ca.Function("f", [qr, dqr, u], [ddqr, lam]),
            ca.Function("to_full", [qr, dqr], [q_full, dq_full]))


def naive_guess(model, nodes, T, step_length=0.4, coordinates="floating"):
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
        if coordinates == "pinned":
            qk, dqk = qk[2:], dqk[2:]
        xs += list(qk) + list(dqk) + [0.0] * model.n_u
    return np.array(xs)


def solve_plain(model, speeds, step_length=0.4, coordinates="floating"):
    """Build once, then cold-solve each speed; returns (build_s, [(speed, status, iters, s,
    objective)])."""
    t0 = time.perf_counter()
    solver, lbw, ubw, lbg, ubg, nodes = build_plain(model, step_length=step_length,
                                                    coordinates=coordinates)
    build = time.perf_counter() - t0
    out = []
    for v in speeds:
        T = step_length / v
        x0 = naive_guess(model, nodes, T, step_length, coordinates)
        t0 = time.perf_counter()
        sol = solver(x0=x0, p=T, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
        dt = time.perf_counter() - t0
        st = solver.stats()
        out.append((v, st["return_status"], st["iter_count"], dt, float(sol["f"])))
    return build, out
