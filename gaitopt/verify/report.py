"""``verify_library``: closed-loop certificate of every library gait and of interpolated speeds
and slopes.

For each gait the hybrid closed loop is simulated, on a model of the ground the gait was designed
for, under the centralised HZD controller, the fixed
point of the Poincaré map on the pre-impact guard is found and the eigenvalues of its linearisation
are computed (:mod:`gaitopt.verify.poincare`). The results are written into the library file under
``verification/`` (atomically, everything else kept) and drawn against the unit circle.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaitopt.config import parse_yaml
from gaitopt.library.interpolate import SlopeLibrary
from gaitopt.library.io import read_library, write_library
from gaitopt.model import parse_model_spec
from gaitopt.verify.controller import Gains
from gaitopt.verify.poincare import analyse
from gaitopt.verify.simulate import HybridSimulator, Limits


@dataclass
class Certificate:
    speed: float
    slope: float
    interpolated: bool
    fixed_point_residual: float
    spectral_radius: float
    eigenvalues: np.ndarray
    stable: bool
    steps_walked: int
    reason: str = ""


def verify_gait(model, gait, gains: Gains, steps: int, limits: Limits = Limits(),
                jacobian: str = "variational") -> Certificate:
    """Walk ``steps`` steps of ``gait`` in closed loop, then find the Poincaré fixed point and
    the eigenvalues of DP (``jacobian``: "variational" or "fd")."""
    sim = HybridSimulator(model, gait, gains, limits)
    run = sim.run(steps=steps, record=False)
    interp = gait.status == "INTERPOLATED"
    if run.fell:
        return Certificate(gait.speed_target, gait.slope, interp, np.nan, np.nan,
                           np.zeros(0, complex), False, run.completed_steps, run.reason)
    try:
        res = analyse(sim, jacobian=jacobian)
    except RuntimeError as exc:
        return Certificate(gait.speed_target, gait.slope, interp, np.nan, np.nan,
                           np.zeros(0, complex), False, run.completed_steps, str(exc))
    return Certificate(gait.speed_target, gait.slope, interp, res.residual,
                       res.spectral_radius, res.eigenvalues, res.stable, run.completed_steps)


def verify_library(path, *, speeds: list[float] | None = None,
                   slopes: list[float] | None = None, steps: int = 3,
                   gains: Gains = Gains(), progress=None,
                   jacobian: str = "variational") -> list[Certificate]:
    """Certify every gait of the library file, the gaits interpolated at ``speeds`` (m/s) on
    each of its slopes and, with ``slopes`` (rad, inside the library's), the gaits interpolated
    in slope (:class:`~gaitopt.library.interpolate.SlopeLibrary`) at ``speeds`` — by default at
    the library speeds of the lower neighbouring slope that both neighbours cover; write the
    results into the file's ``verification`` group. Each gait walks on a model of its own
    ground slope (the file's model YAML with ``ground_slope`` set to the gait's)."""
    from gaitopt.verify.trajectory import model_on_ground

    path = Path(path)
    lib = read_library(path)
    data = parse_yaml(lib.model_yaml, path)
    models: dict = {}

    def model_on(slope: float):
        key = round(float(slope), 12)
        if key not in models:
            models[key] = model_on_ground(data, key, path)
        return models[key]

    # admissibility as the gaits were designed: the run's friction coefficient
    mu = json.loads(lib.config_json).get("gait", {}).get("friction_coefficient", 0.7)
    limits = Limits(friction_coefficient=float(mu))
    items = list(lib.gaits)
    if speeds or slopes:
        table = SlopeLibrary(lib.gaits)
        for slope in table.slopes:
            items += [table.at(v, float(slope)) for v in speeds or []]
        for slope in slopes or []:
            j, k = table.neighbours(slope)
            if j == k:       # a library slope: its gaits (and ``speeds``) are in the list
                continue
            at = speeds
            if not at:
                lo, hi = table.speed_range(slope)
                at = [float(v) for v in table.libraries[j].speeds if lo <= v <= hi]
            items += [table.at(v, slope) for v in at]
    certs = []
    for i, g in enumerate(items):
        c = verify_gait(model_on(g.slope), g, gains, steps, limits, jacobian)
        certs.append(c)
        if progress:
            progress(i + 1, len(items), c)
    ver = {"method": "centralised IO-linearising HZD controller; Poincare section on the last "
                     "guard; DP on a chart of the section (" + (
                         "variational equations with saltation at each event" if jacobian ==
                         "variational" else "central finite differences") + "); Newton",
           "eps": gains.eps, "kbar_p": gains.kbar_p, "steps": steps, "jacobian": jacobian}
    for i, c in enumerate(certs):
        ver[str(i)] = {"speed_mps": c.speed, "slope_rad": c.slope,
                       "interpolated": bool(c.interpolated),
                       "fixed_point_residual": c.fixed_point_residual,
                       "spectral_radius": c.spectral_radius, "stable": bool(c.stable),
                       "steps_walked": c.steps_walked, "reason": c.reason,
                       "eigenvalues_real": np.real(c.eigenvalues),
                       "eigenvalues_imag": np.imag(c.eigenvalues)}
    lib.verification = ver
    write_library(path, lib, base_type=parse_model_spec(data, path).base.type)
    return certs


def plot_eigenvalues(certs: list[Certificate], path) -> Path:
    from matplotlib import cm

    from gaitopt.viz import style

    fig, ax = style.new_figure(5.5, 5.5)
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k-", lw=1)
    speeds = np.array([c.speed for c in certs]) if certs else np.zeros(1)
    lo, hi = speeds.min(), max(speeds.max(), speeds.min() + 1e-9)
    slopes = sorted({round(c.slope, 12) for c in certs})
    if len(slopes) <= 1:
        # one slope: colour and legend entry per gait, crosses for interpolated speeds
        for c in certs:
            col = cm.viridis(0.05 + 0.85 * (c.speed - lo) / (hi - lo))
            ax.plot(np.real(c.eigenvalues), np.imag(c.eigenvalues),
                    "x" if c.interpolated else "o", color=col, ms=6,
                    label=f"{c.speed:.3f} m/s" + (" (interp.)" if c.interpolated else ""))
    else:
        # a speed x slope library: colour is the speed (colour bar), the marker the slope,
        # open markers the interpolated gaits
        markers = "osD^vP*hX<>"
        for i, slope in enumerate(slopes):
            group = [c for c in certs if abs(c.slope - slope) < 1e-12]
            interp = all(g.interpolated for g in group)     # a slope between library slopes
            first = True
            for c in group:
                if not c.eigenvalues.size:
                    continue
                col = cm.viridis(0.05 + 0.85 * (c.speed - lo) / (hi - lo))
                ax.plot(np.real(c.eigenvalues), np.imag(c.eigenvalues), markers[i % len(markers)],
                        color=col, ms=6, mfc="none" if c.interpolated else col,
                        label=(f"slope {slope:+.3f} rad" + (" (interp.)" if interp else ""))
                        if first else None)
                first = False
        sm = cm.ScalarMappable(cmap=cm.viridis, norm=None)
        sm.set_clim(lo - 0.05 / 0.85 * (hi - lo), hi + 0.10 / 0.85 * (hi - lo))
        fig.colorbar(sm, ax=ax, shrink=0.7, label="speed (m/s)")
    ax.set_aspect("equal")
    ax.set_xlim(-1.2, 1.2)
    ax.set_ylim(-1.2, 1.2)
    ax.grid(alpha=0.3)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.set_title("Poincaré eigenvalues and the unit circle")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower left", ncol=2)
    else:
        ax.text(0.0, 0.0, "no certified gait", ha="center", va="center", color="0.4")
    path = Path(path)
    style.save(fig, path)
    return path
