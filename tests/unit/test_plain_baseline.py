"""The benchmark's plain baselines (benchmarks/plain_baseline.py) are the rabbit's physics.

Its ratios mean something only if it solves the same problem: its five-angle dynamics must be
the floating-base model's constrained dynamics with the stance foot held (gaitopt's own KKT
solve of the point-foot contact), its ground force the contact force of that solve.
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

from plain_baseline import floating_dynamics, pinned_dynamics  # noqa: E402

from gaitopt.model import load_model  # noqa: E402


def test_pinned_dynamics_equal_the_held_foot_kkt_solve():
    rabbit = load_model(ROOT / "configs" / "models" / "rabbit.yaml")
    f, to_full = pinned_dynamics(rabbit)
    floating = floating_dynamics(rabbit)
    kkt = rabbit.contacts["point_foot"].kkt
    foot = rabbit.point_position("stance_foot")
    J_foot = rabbit.point_jacobian("stance_foot")
    rng = np.random.default_rng(3)
    for _ in range(5):
        qr, dqr = 0.5 * rng.normal(size=5), rng.normal(size=5)
        u = 20.0 * rng.normal(size=4)
        ddqr, lam = (np.asarray(a).ravel() for a in f(qr, dqr, u))
        q, dq = (np.asarray(a).ravel() for a in to_full(qr, dqr))
        # the foot is at the origin and at rest
        assert np.allclose(np.asarray(foot(q)).ravel(), 0.0, atol=1e-14)
        assert np.allclose(np.asarray(J_foot(q)) @ dq, 0.0, atol=1e-12)
        ddq_ref, lam_ref = (np.asarray(a).ravel() for a in kkt(q, dq, rabbit.B @ u))
        assert np.allclose(ddqr, ddq_ref[2:], rtol=1e-9, atol=1e-9)
        assert np.allclose(lam, lam_ref, rtol=1e-9, atol=1e-9)
        # the floating baseline's own KKT solve, too
        ddq_f, lam_f = (np.asarray(a).ravel() for a in floating(q, dq, u))
        assert np.allclose(ddq_f, ddq_ref, rtol=1e-9, atol=1e-9)
        assert np.allclose(lam_f, lam_ref, rtol=1e-9, atol=1e-9)
