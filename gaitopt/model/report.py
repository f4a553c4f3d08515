"""Plain-text summary of a model (used by ``gaitopt model show``)."""

from __future__ import annotations

import math


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = ["  " + fmt.format(*header), "  " + fmt.format(*["-" * w for w in widths])]
    out += ["  " + fmt.format(*map(str, r)) for r in rows]
    return out


def model_report(model) -> str:
    spec = model.spec
    lines = [f"model {spec.name}  (hash {model.hash}, {spec.format})"]
    if model.source:
        lines.append(f"file: {model.source}")
    if spec.description:
        lines.append("  " + " ".join(spec.description.split()))
    b = spec.base
    lines.append(f"degrees of freedom: {model.n_q}  ({b.type} base at {b.link}: "
                 f"{', '.join(b.coordinates)})")
    lines.append(f"robot inputs u ({model.n_u}): {', '.join(model.robot_joints) or '-'}")
    lines.append(f"human inputs v ({model.n_h}): {', '.join(model.human_joints) or '-'}")
    lines.append(f"gravity {spec.gravity.value} m/s^2, ground slope {spec.ground_slope.rad:.4g} "
                 f"rad")
    lines.append("")
    rows = []
    for i, name in enumerate(model.coordinates):
        if i < len(b.coordinates):
            rows.append([i, name, "base", "", ""])
            continue
        ln = spec.joint_links[i - len(b.coordinates)]
        j = spec.links[ln].joint
        lo, hi = j.limits.rad
        who = [g for g, js in (("robot", model.robot_joints), ("human", model.human_joints))
               if name in js]
        rows.append([i, name, f"joint {spec.links[ln].parent}->{ln}",
                     f"[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg", "+".join(who) or
                     "passive"])
    lines.append("coordinates q:")
    lines += _table(rows, ["#", "name", "kind", "limits", "input"])
    lines.append("")
    rows = []
    for ln, link in spec.links.items():
        extra = sum(pm.mass.value for pm in link.point_masses.values())
        mass = f"{link.mass.value:g}" + (f" + {extra:g} point" if extra else "")
        rows.append([ln, link.parent or "(base)", mass, f"{link.inertia.value:g}",
                     f"{link.length.value:g}", f"({link.com.value[0]:g}, {link.com.value[1]:g})"])
    lines.append("links:")
    lines += _table(rows, ["link", "parent", "mass kg", "inertia kg*m^2", "length m",
                           "com m (link frame)"])
    lines.append(f"  total mass: {spec.total_mass:g} kg")
    lines.append("")
    lines.append("contacts:")
    rows = [[n, c.kind, c.n_c, ", ".join(c.row_names)] for n, c in model.contacts.items()]
    lines += _table(rows, ["name", "kind", "rows", "constraints"])
    lines.append("")
    lines.append(f"domains of one step ({len(model.hybrid)}):")
    lines += ["  " + s for s in model.hybrid.describe()]
    return "\n".join(lines)
