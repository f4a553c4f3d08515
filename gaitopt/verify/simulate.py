"""Hybrid closed-loop simulation of a gait under its HZD controller.

Each domain's constrained dynamics are integrated (scipy ``solve_ivp``, RK45, tight tolerances)
under the controller of :mod:`gaitopt.verify.controller`, with event detection on the domain's guard
(crossed downwards). At the guard the model's reset (impact, relabel, change of frame) hands the
state to the next domain. The run stops with a reason, instead of integrating nonsense, when the
walker falls or leaves the domain of admissibility: hip below a height, normal force below zero,
friction cone violated, phase variable outside [-margin, 1 + margin], or a domain that does not
reach its guard within a time limit, a joint beyond its limits, or a step far shorter than the
gait's (a stumble). Everything is deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from gaitopt.numeric import to_numpy
from gaitopt.verify.controller import DomainController, Gains


@dataclass
class DomainSegment:
    domain: str
    t: np.ndarray        # (N,) s from the start of the run
    x: np.ndarray        # (2 n_q, N)
    u: np.ndarray        # (n_u, N) N*m
    lam: np.ndarray      # (n_c, N)


@dataclass
class SimulationResult:
    segments: list[DomainSegment] = field(default_factory=list)
    x_minus: list[np.ndarray] = field(default_factory=list)   # state before each step's last reset
    x_plus: list[np.ndarray] = field(default_factory=list)    # state after it
    step_times: list[float] = field(default_factory=list)
    completed_steps: int = 0
    fell: bool = False
    reason: str = ""


@dataclass(frozen=True)
class Limits:
    min_hip_height_fraction: float = 0.5   # of the standing hip height
    phase_margin: float = 0.25
    friction_coefficient: float = 0.7
    time_factor: float = 3.0               # a domain may last this many times the gait's
    min_step_fraction: float = 0.25        # a shorter step than this fraction is a stumble
    joint_limit_tolerance: float = 0.02    # rad beyond a joint limit (gaits may ride on one)
    contact_tolerance: float = 2e-3        # of the body weight, on the normal force and friction


class HybridSimulator:
    """Closed loop of ``model`` walking ``gait`` (a :class:`~gaitopt.library.gait.Gait`)."""

    def __init__(self, model, gait, gains: Gains = Gains(), limits: Limits = Limits(),
                 hip_point: str | None = None, rtol: float = 1e-9, atol: float = 1e-10):
        self.model = model
        self.gait = gait
        self.gains = gains
        self.limits = limits
        self.rtol, self.atol = rtol, atol
        n = model.n_q
        q0 = np.zeros(n)
        P = to_numpy(model.points_position(q0)).reshape(2, -1)
        hip_point = hip_point or gait.domains[0].phase_point
        self._hip_index = model.point_names.index(hip_point)
        self.min_hip = limits.min_hip_height_fraction * float(
            P[1, self._hip_index] - P[1].min())
        self.controllers, self.funcs = [], []
        slope = gait.slope
        nvec = ca.DM([-np.sin(slope), np.cos(slope)])
        tvec = ca.DM([np.cos(slope), np.sin(slope)])
        for d_traj, d in zip(gait.domains, model.hybrid):
            ctl = DomainController(model, d, d_traj.outputs, d_traj.alpha.shape[1] - 1,
                                   d_traj.velocity_output, d_traj.phase_point,
                                   d_traj.stance_point, gains)
            self.controllers.append(ctl)
            x = ca.MX.sym("x", 2 * n)
            q, dq = x[:n], x[n:]
            vd = gait.v_d if np.isfinite(gait.v_d) else 0.0
            ddq, lam, u = ctl.closed_loop(q, dq, ca.DM(d_traj.alpha), ca.DM(d_traj.beta), vd,
                                          ca.DM.zeros(n))
            tau = ca.DM(model.B) @ u
            c = d.contact
            ix, iy = c.row_names.index(f"{c.point}.x"), c.row_names.index(f"{c.point}.y")
            F = ca.vertcat(lam[ix], lam[iy])
            Fn, Ft = ca.dot(nvec, F), ca.dot(tvec, F)
            hip = model.points_position(q)[:, self._hip_index]
            s = ctl.outs.s(q, ca.DM(d_traj.beta))
            nb = len(model.spec.base.coordinates)
            lim = model.joint_limits
            tol = limits.joint_limit_tolerance
            margins = ca.vertcat(q[nb:] - ca.DM(lim[:, 0]) + tol, ca.DM(lim[:, 1]) + tol - q[nb:])
            ftol = limits.contact_tolerance * model.spec.total_mass * model.gravity
            events = ca.vertcat(
                d.guard.function(q, dq, tau),                               # 0: guard
                ca.dot(nvec, hip) - self.min_hip,                           # 1: hip height
                Fn + ftol,                                                  # 2: unilateral
                limits.friction_coefficient * Fn - ca.fabs(Ft) + ftol,      # 3: friction
                s + limits.phase_margin,                                    # 4: phase low
                1 + limits.phase_margin - s,                                # 5: phase high
                ca.mmin(margins))                                           # 6: joint limits
            self.funcs.append(ca.Function(f"sim_{d.name}", [x], [ca.vertcat(dq, ddq), events,
                                                                  u, lam]))
        self._reasons = ["", "hip below the minimum height (fall)", "normal force below zero",
                         "friction cone violated", "phase variable below its range",
                         "phase variable above its range", "joint limit exceeded"]

    def _domain(self, i: int, x0: np.ndarray, t0: float, result: SimulationResult):
        f = self.funcs[i]
        cache: dict = {}

        def ev(x):
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                cache[key] = [to_numpy(o) for o in f(x)]
            return cache[key]

        def rhs(_t, x):
            return ev(x)[0]

        events = []
        for k in range(len(self._reasons)):
            def e(_t, x, k=k):
                return float(np.atleast_1d(ev(x)[1])[k])
            e.terminal = True
            e.direction = -1
            events.append(e)
        t_max = self.limits.time_factor * max(self.gait.domains[i].duration, 1e-3)
        sol = solve_ivp(rhs, (t0, t0 + t_max), x0, method="RK45", rtol=self.rtol,
                        atol=self.atol, events=events, dense_output=False, max_step=t_max / 20)
        us, lams = [], []
        for col in sol.y.T:
            _, _, u, lam = ev(col)
            us.append(np.atleast_1d(u))
            lams.append(np.atleast_1d(lam))
        result.segments.append(DomainSegment(self.gait.domains[i].name, sol.t, sol.y,
                                             np.array(us).T, np.array(lams).T))
        hit = [k for k in range(len(self._reasons)) if sol.t_events[k].size]
        if not hit:
            return None, sol.t[-1], f"domain {self.gait.domains[i].name} did not reach its " \
                                    f"guard within {t_max:.2f} s"
        first = min(hit, key=lambda k: sol.t_events[k][0])
        if first != 0:
            return None, sol.t_events[first][0], self._reasons[first]
        return sol.y_events[0][0], sol.t_events[0][0], ""

    def run(self, x_plus: np.ndarray | None = None, steps: int = 1) -> SimulationResult:
        """Simulate ``steps`` steps from ``x_plus`` (default: the gait's own start state)."""
        n = self.model.n_q
        x = np.array(self.gait.x_plus if x_plus is None else x_plus, float)
        res = SimulationResult()
        t = 0.0
        for _ in range(steps):
            t_step = t
            for i, d in enumerate(self.model.hybrid):
                x_end, t, reason = self._domain(i, x, t, res)
                if x_end is None:
                    res.fell, res.reason = True, reason
                    return res
                qp, dqp = d.reset.function(x_end[:n], x_end[n:])
                x_new = np.concatenate([to_numpy(qp), to_numpy(dqp)])
                if i == len(self.model.hybrid) - 1:
                    res.x_minus.append(x_end)
                    res.x_plus.append(x_new)
                    res.step_times.append(t - t_step)
                    if t - t_step < self.limits.min_step_fraction * self.gait.step_duration:
                        res.fell = True
                        res.reason = (f"the step ended after {t - t_step:.3f} s, less than "
                                      f"{self.limits.min_step_fraction:g} of the gait's "
                                      f"{self.gait.step_duration:.3f} s (stumble)")
                        return res
                x = x_new
            res.completed_steps += 1
        return res
