"""What a warm-started sweep step's iterations depend on: IPOPT's warm start from parts of the
answer.

Run:  python benchmarks/bench_warm_start.py

Builds the shipped rabbit library in this process (configs/runs/rabbit.yaml: its seed at 0.55 m/s
and the chains up and down the speeds, with multipliers), then re-solves every step of those
chains that has a predictor (the third gait of a chain on: 7 steps) with the run's warm-start
instance, started from

* the gait's own primal-dual solution (the floor: what a perfect predictor would give),
* its exact primal point with the neighbour's multipliers, or with only one kind of multiplier
  (constraints ``lam_g`` or bounds ``lam_x``) exact,
* the secant (the sweep's predictor), a quadratic through the last three gaits, each with the
  multipliers extrapolated the same way too, and the exact primal point with quadratically
  extrapolated multipliers,

and prints per variant the iterations of each step, their sum and the median wall time. Every
variant must reach the library's gait (objective to 1e-6, relative); a step that does not is
marked. The iterations are this machine's IPOPT path, not a timing: they do not vary from run to
run.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gaitopt.library.sweep import LibraryBuilder, secant_guess  # noqa: E402
from gaitopt.model import load_model  # noqa: E402
from gaitopt.runconfig import load_run_config  # noqa: E402

RUN = ROOT / "configs" / "runs" / "rabbit.yaml"


def extrapolate(values, speeds, v):
    """Lagrange extrapolation of ``values`` (one array per speed in ``speeds``) to speed v."""
    out = np.zeros_like(values[0])
    for i, vi in enumerate(speeds):
        w = np.prod([(v - vj) / (vi - vj) for j, vj in enumerate(speeds) if j != i])
        out = out + w * values[i]
    return out


def main() -> int:
    cfg = load_run_config(RUN)
    model = load_model(cfg.model_path(RUN))
    b = LibraryBuilder(model, cfg)
    res = b.run()
    if res.failures:
        print("the library has failures; nothing to measure", file=sys.stderr)
        return 1
    s = b.solver
    gaits = {round(g.speed_target, 9): g for g in res.gaits}
    seed = cfg.library.seed_speed_mps
    speeds = sorted(gaits)
    up = [v for v in speeds if v >= seed]
    down = [v for v in reversed(speeds) if v <= seed]
    steps = [(chain[k - 2], chain[k - 1], chain[k]) for chain in (up, down)
             for k in range(2, len(chain))]
    lbx, ubx = s.lbx, s.ubx

    def line(gs, attr, v):
        """``attr`` of the gaits ``gs`` extrapolated to speed v through all of them."""
        return extrapolate([getattr(g, attr) for g in gs], [g.speed_target for g in gs], v)

    def secant(gs, v):   # the sweep's own predictor, through the last two gaits
        return secant_guess(gs[-2], gs[-1], v, lbx, ubx).x

    # each start: (gaits before v in its chain, up to three; the gait at v; v) -> x, lam_x, lam_g
    variants = {
        "own primal-dual solution": lambda gs, t, v: (t.x, t.lam_x, t.lam_g),
        "exact x, neighbour's multipliers": lambda gs, t, v: (t.x, gs[-1].lam_x, gs[-1].lam_g),
        "exact x and lam_g, neighbour's lam_x": lambda gs, t, v: (t.x, gs[-1].lam_x, t.lam_g),
        "exact x and lam_x, neighbour's lam_g": lambda gs, t, v: (t.x, t.lam_x, gs[-1].lam_g),
        "secant x (the sweep's predictor)": lambda gs, t, v: (secant(gs, v), gs[-1].lam_x,
                                                             gs[-1].lam_g),
        "quadratic x through three gaits": lambda gs, t, v: (
            np.clip(line(gs, "x", v), lbx, ubx), gs[-1].lam_x, gs[-1].lam_g),
        "secant x and multipliers": lambda gs, t, v: (
            secant(gs, v), line(gs[-2:], "lam_x", v), line(gs[-2:], "lam_g", v)),
        "quadratic x and multipliers": lambda gs, t, v: (
            np.clip(line(gs, "x", v), lbx, ubx), line(gs, "lam_x", v), line(gs, "lam_g", v)),
        "exact x, quadratic multipliers": lambda gs, t, v: (
            t.x, line(gs, "lam_x", v), line(gs, "lam_g", v)),
    }
    print(f"rabbit sweep steps with a predictor: "
          f"{', '.join(f'{a:.2f}->{c:.2f}' for _, a, c in steps)}")
    width = max(map(len, variants))
    for name, start in variants.items():
        its, walls = [], []
        for _, _, v in steps:
            chain = up if v > seed else down
            k = chain.index(v)
            x0, lam_x, lam_g = start([gaits[c] for c in chain[max(k - 3, 0):k]], gaits[v], v)
            t0 = time.perf_counter()
            r = s.solve([v, model.slope], x0, lam_x, lam_g)
            walls.append(time.perf_counter() - t0)
            same = abs(r.objective - gaits[v].objective) <= 1e-6 * abs(gaits[v].objective)
            its.append(f"{r.iterations}" + ("" if r.succeeded else " " + r.ipopt_status)
                       + ("" if same or not r.succeeded else " (another optimum)"))
        total = sum(int(i.split()[0]) for i in its)
        print(f"  {name:<{width}}  [{', '.join(its)}]  sum {total:3d}  median "
              f"{statistics.median(walls):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
