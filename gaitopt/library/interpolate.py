"""Linear interpolation between neighbouring gaits, eqs. (15)-(16) of the HZD exoskeleton paper.

    zeta = (v - v_i) / (v_{i+1} - v_i),   v_i <= v < v_{i+1}
    {alpha, beta, v_d, x^O}(v) = (1 - zeta) {...}^i + zeta {...}^{i+1},   with v_d = v

Orbit states (q, dq, ddq, u, v, lam and node times) are interpolated node by node on the common
normalised time grid of each domain; domain durations interpolate with them. At a library speed
``at`` returns that gait itself. A speed outside the library is an error unless ``clip=True``.
"""

from __future__ import annotations

import copy

import numpy as np

from gaitopt.errors import GaitoptError
from gaitopt.library.gait import Gait


class OutOfRange(GaitoptError):
    pass


class GaitLibrary:
    """Accepted gaits of one slope, sorted by target speed, with interpolation."""

    def __init__(self, gaits: list[Gait], slope: float | None = None):
        if slope is not None:
            gaits = [g for g in gaits if abs(g.slope - slope) < 1e-12]
        gaits = [g for g in gaits if g.accepted]
        if not gaits:
            raise GaitoptError("the library holds no accepted gait" +
                               (f" at slope {slope}" if slope is not None else ""))
        slopes = {round(g.slope, 12) for g in gaits}
        if len(slopes) > 1:
            raise GaitoptError(f"gaits of several slopes {sorted(slopes)}: choose one")
        self.gaits = sorted(gaits, key=lambda g: g.speed_target)
        self.speeds = np.array([g.speed_target for g in self.gaits])

    @property
    def range(self) -> tuple[float, float]:
        return float(self.speeds[0]), float(self.speeds[-1])

    def at(self, speed: float, *, clip: bool = False) -> Gait:
        lo, hi = self.range
        if not lo <= speed <= hi:
            if not clip:
                raise OutOfRange(f"speed {speed} m/s is outside the library [{lo}, {hi}] m/s "
                                 "(pass clip=True to use the nearest end)")
            speed = min(max(speed, lo), hi)
        i = int(np.searchsorted(self.speeds, speed, side="right") - 1)
        i = min(max(i, 0), len(self.gaits) - 1)
        if self.speeds[i] == speed:
            return self.gaits[i]
        a, b = self.gaits[i], self.gaits[i + 1]
        zeta = (speed - a.speed_target) / (b.speed_target - a.speed_target)
        return interpolate(a, b, zeta, speed)


def interpolate(a: Gait, b: Gait, zeta: float, speed: float) -> Gait:
    """(1 - zeta) a + zeta b for every gait parameter and orbit array (eq. (16))."""
    if len(a.domains) != len(b.domains) or any(
            da.q.shape != db.q.shape or da.alpha.shape != db.alpha.shape
            for da, db in zip(a.domains, b.domains)):
        raise GaitoptError("gaits on different grids cannot be interpolated")
    out = copy.deepcopy(a)

    def mix(x, y):
        return (1.0 - zeta) * np.asarray(x) + zeta * np.asarray(y)

    for do, da, db in zip(out.domains, a.domains, b.domains):
        for name in ("t", "q", "dq", "ddq", "u", "v", "lam", "alpha", "beta"):
            setattr(do, name, mix(getattr(da, name), getattr(db, name)))
        for name in ("dq_plus", "impulse"):
            if getattr(da, name) is not None and getattr(db, name) is not None:
                setattr(do, name, mix(getattr(da, name), getattr(db, name)))
    out.speed_target = speed
    out.step_length = float(mix(a.step_length, b.step_length))
    out.v_d = speed if any(d.velocity_output for d in a.domains) else float("nan")
    out.objective = float("nan")
    out.status = "INTERPOLATED"
    out.ipopt_status = ""
    out.solve_stats = {"zeta": zeta, "from_speeds": [a.speed_target, b.speed_target]}
    out.residuals = {}
    out.reason = f"interpolated between {a.speed_target} and {b.speed_target} m/s"
    out.x = out.lam_x = out.lam_g = None
    return out
