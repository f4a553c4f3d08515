"""Planar forward kinematics of a rigid-body tree, as CasADi SX expressions.

Conventions (shared by every model): world x forward, y up, angles counter-clockwise positive. A
link frame sits at the link's joint; its absolute angle is ``parent angle + q_joint + offset`` and
its origin is the parent's joint point expressed in the world. For a floating base the first three
coordinates are the base frame's world position (m) and absolute angle (rad); for a pinned base the
first coordinate is the base frame's absolute angle and its origin is the world origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from gaitopt.model.params import ModelSpec


def rot(angle):
    """2x2 rotation matrix of ``angle`` (rad); works on floats, numpy arrays and SX."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def cross2(a, b):
    """Planar cross product a_x b_y - a_y b_x of two 2-vectors."""
    return a[0] * b[1] - a[1] * b[0]


@dataclass(frozen=True)
class Frame:
    origin: ca.SX  # (2,) world position of the link frame, m
    angle: ca.SX   # absolute angle of the link frame, rad


class TreeKinematics:
    """Symbolic kinematics of ``spec`` in the configuration symbol ``q`` (SX, shape (n_q, 1)).

    Attributes
    ----------
    frames : dict link name -> :class:`Frame`
    points : dict point name -> SX (2,) world position, m
    coms : dict link name -> SX (2,) world position of the link's own centre of mass, m
    point_masses : list of (mass kg, SX (2,) world position)
    """

    def __init__(self, spec: ModelSpec, q: ca.SX):
        self.spec = spec
        self.q = q
        idx = {name: i for i, name in enumerate(spec.coordinates)}
        frames: dict[str, Frame] = {}
        b = spec.base
        if b.type == "floating":
            frames[b.link] = Frame(ca.vertcat(q[0], q[1]), q[2])
        else:
            frames[b.link] = Frame(ca.SX.zeros(2, 1), q[0])
        for ln in spec.joint_links:
            link = spec.links[ln]
            parent = frames[link.parent]
            at_local = ca.DM(spec.links[link.parent].points[link.joint.at].value)
            origin = parent.origin + rot(parent.angle) @ at_local
            angle = parent.angle + q[idx[link.joint.name]] + math.radians(link.joint.offset_deg)
            frames[ln] = Frame(origin, angle)
        self.frames = frames
        self.points = {}
        self.coms = {}
        self.point_masses = []
        for ln, link in spec.links.items():
            f = frames[ln]
            R = rot(f.angle)
            for pn, pos in link.points.items():
                self.points[pn] = f.origin + R @ ca.DM(pos.value)
            self.coms[ln] = f.origin + R @ ca.DM(link.com.value)
            for pm in link.point_masses.values():
                self.point_masses.append((pm.mass.value, self.points[pm.at]))

    def to_world(self, link: str, local) -> ca.SX:
        """World position of a point given in ``link``'s frame."""
        f = self.frames[link]
        return f.origin + rot(f.angle) @ ca.DM(local)

    def bodies(self):
        """Yield (mass kg, inertia about COM kg*m^2, COM position SX(2), angle SX) of every body;
        point masses have zero rotational inertia."""
        for ln, link in self.spec.links.items():
            yield link.mass.value, link.inertia.value, self.coms[ln], self.frames[ln].angle
        for m, p in self.point_masses:
            yield m, 0.0, p, None

    def com(self) -> ca.SX:
        """World position of the whole-body centre of mass (2,), m."""
        total = 0.0
        acc = ca.SX.zeros(2, 1)
        for m, _, c, _ in self.bodies():
            total += m
            acc += m * c
        return acc / total
