"""Draw a model at a configuration: links, joints, centres of mass, contact points, ground."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Circle, Wedge

from gaitopt.numeric import call
from gaitopt.viz import style


def draw_model(model, q, ax, *, labels: bool = True, alpha: float = 1.0) -> None:
    """Draw ``model`` at configuration ``q`` (n_q,) on the matplotlib axes ``ax`` (metres)."""
    q = np.asarray(q, float)
    spec = model.spec
    frames = call(model.link_frames, q)            # (3, n_links): x, y, angle
    coms = call(model.link_coms, q)                 # (2, n_links)
    P = call(model.points_position, q).reshape(2, -1)
    pts = {n: P[:, i] for i, n in enumerate(model.point_names)}
    owner = spec.point_owner()
    contact_points = {c.point for c in spec.contacts.values() for c in c.constraints
                      if hasattr(c, "point")}
    lw = 6.0
    for i, ln in enumerate(model.link_names):
        origin = frames[:2, i]
        color = style.side_color(ln)
        ends = [pts[p] for p, o in owner.items() if o == ln]
        ends += [frames[:2, model.link_names.index(c)] for c in spec.joint_links
                 if spec.links[c].parent == ln]
        for e in ends:
            ax.plot([origin[0], e[0]], [origin[1], e[1]], "-", color=color, lw=lw,
                    solid_capstyle="round", alpha=alpha, zorder=2)
        if len(ends) >= 2:  # a plate (foot, pelvis): close the outline
            ring = np.array(ends + [ends[0]])
            ax.fill(ring[:, 0], ring[:, 1], color=color, alpha=0.25 * alpha, zorder=1)
        # centre of mass: the usual quartered disc
        r = 0.018
        c = coms[:, i]
        for k, fill in enumerate(("k", "w", "k", "w")):
            ax.add_patch(Wedge(c, r, 90 * k, 90 * (k + 1), color=fill, alpha=alpha, zorder=5))
        ax.add_patch(Circle(c, r, fill=False, lw=0.8, color="k", alpha=alpha, zorder=5))
        for pm in spec.links[ln].point_masses.values():
            p = pts[pm.at]
            ax.add_patch(Circle(p, 0.035, color=style.COM, alpha=0.8 * alpha, zorder=4))
    for ln in spec.joint_links:
        o = frames[:2, model.link_names.index(ln)]
        ax.add_patch(Circle(o, 0.014, facecolor="w", edgecolor="k", lw=1.2, alpha=alpha,
                            zorder=6))
    for name in contact_points:
        p = pts[name]
        ax.plot(p[0], p[1], marker="v", color="k", ms=7, alpha=alpha, zorder=7)
        if labels:
            ax.annotate(name, p, textcoords="offset points", xytext=(4, -12), fontsize=7)


def plot_model(model, q, path=None, *, title: str | None = None):
    """Figure of ``model`` at ``q`` with the ground line; saved to ``path`` if given."""
    fig, ax = style.new_figure()
    draw_model(model, q, ax)
    P = call(model.points_position, q).reshape(2, -1)
    F = call(model.link_frames, q)[:2]
    allp = np.hstack([P, F])
    lo, hi = allp.min(axis=1) - 0.25, allp.max(axis=1) + 0.25
    xs = np.array([lo[0], hi[0]])
    ax.plot(xs, np.tan(model.slope) * xs, color=style.GROUND, lw=2, zorder=0)
    ax.fill_between(xs, np.tan(model.slope) * xs, lo[1] - 0.1, color=style.GROUND, alpha=0.15,
                    zorder=0)
    ax.set_aspect("equal")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(min(lo[1], -0.05), hi[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{model.name}: {model.n_q} DoF, {model.spec.total_mass:.2f} kg")
    ax.grid(alpha=0.3)
    if path is not None:
        style.save(fig, path)
    return fig
