"""The hybrid model of one step: ordered domains, each with its contact, guard and reset.

A domain's continuous phase is the constrained dynamics of its contact mode; it ends when its guard
function g(q, dq, tau) decreases through zero (eq. (6) of the HZD exoskeleton paper: H = 0 with
dH/dt < 0). Its reset then applies, in order, the plastic impact of the named contact (eq. (7)),
the leg relabelling and the change of reference frame, and hands the state to the next domain;
the last domain's reset starts the next step.

Guards:

* ``point_height``: g = height of the named point above the ground (m); a swing-foot strike.
* ``cop_reaches``: g = (distance along the ground from the flat foot's constrained point to the
  named point) - (centre-of-pressure offset) (m): the flat foot starts to rotate about that point
  (the |c_p| = l_f condition of Sec. V-B of the total energy shaping paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from gaitopt.model.impact import impact_function


@dataclass(frozen=True)
class Guard:
    kind: str
    point: str
    function: ca.Function  # (q, dq, tau) -> g, scalar
    of_force: ca.Function  # (q, lam) -> g, scalar: the same guard given the contact force

    def describe(self) -> str:
        if self.kind == "point_height":
            return f"height of {self.point} reaches 0"
        return f"centre of pressure reaches {self.point}"


@dataclass(frozen=True)
class Reset:
    impact: str | None
    relabel: bool
    reframe: str | None
    function: ca.Function  # (q, dq_minus) -> (q_plus, dq_plus)
    impact_map: ca.Function | None  # (q, dq_minus) -> (dq_plus, impulse)

    @property
    def has_impact(self) -> bool:
        return self.impact is not None

    def describe(self) -> str:
        parts = []
        if self.impact:
            parts.append(f"impact({self.impact})")
        if self.relabel:
            parts.append("relabel")
        if self.reframe:
            parts.append(f"reframe({self.reframe})")
        return " -> ".join(parts) or "identity"


@dataclass(frozen=True)
class DomainModel:
    index: int
    name: str
    contact: object  # ContactMode
    guard: Guard
    reset: Reset
    next_index: int


class HybridModel:
    """Ordered domains of one step of ``model`` (built from the model file's ``domains``)."""

    def __init__(self, model):
        self.model = model
        spec = model.spec
        n = len(spec.domains)
        self.domains: list[DomainModel] = []
        for i, d in enumerate(spec.domains):
            contact = model.contacts[d.contact]
            guard = Guard(d.guard.kind, d.guard.point, *self._guard_function(d, contact))
            reset = self._reset(d)
            self.domains.append(DomainModel(i, d.name, contact, guard, reset, (i + 1) % n))

    def __len__(self) -> int:
        return len(self.domains)

    def __iter__(self):
        return iter(self.domains)

    def __getitem__(self, key):
        if isinstance(key, str):
            for d in self.domains:
                if d.name == key:
                    return d
            raise KeyError(key)
        return self.domains[key]

    def _guard_function(self, d, contact) -> ca.Function:
        m = self.model
        n = m.n_q
        q, dq, tau = ca.MX.sym("q", n), ca.MX.sym("dq", n), ca.MX.sym("tau", n)
        lam = ca.MX.sym("lam", contact.n_c)
        if d.guard.kind == "point_height":
            g_sx = m.height_above_ground(d.guard.point)
            g = ca.Function("height", [m.q], [g_sx])(q)
            g_f = g
        else:
            kin = m.kin
            t = np.array([np.cos(m.slope), np.sin(m.slope)])
            dist_sx = ca.dot(ca.DM(t), kin.points[d.guard.point] - kin.points[contact.point])
            dist = ca.Function("dist", [m.q], [dist_sx])(q)
            g = dist - contact.cop_offset(contact.lam(q, dq, tau))
            g_f = dist - contact.cop_offset(lam)
        return (ca.Function(f"guard_{d.name}", [q, dq, tau], [g], ["q", "dq", "tau"], ["g"]),
                ca.Function(f"guard_force_{d.name}", [q, lam], [g_f], ["q", "lam"], ["g"]))

    def reset_with_locked(self, index: int, locked: tuple[str, ...]) -> Reset:
        """The reset of domain ``index`` with ``locked`` coordinates held rigid through its
        impact (see :func:`gaitopt.model.impact.impact_function`)."""
        return self._reset(self.model.spec.domains[index], tuple(locked))

    def _reset(self, d, locked: tuple[str, ...] = ()) -> Reset:
        m = self.model
        n = m.n_q
        q, dq = ca.MX.sym("q", n), ca.MX.sym("dq_minus", n)
        qp, dqp = q, dq
        imp = None
        if d.reset.impact is not None:
            imp = impact_function(m, m.contacts[d.reset.impact], locked)
            dqp = imp(qp, dqp)[0]
        if d.reset.relabel:
            qp, dqp = m.relabel(qp, dqp)
        if d.reset.reframe is not None:
            qp, dqp = m.reframe(d.reset.reframe)(qp, dqp)
        f = ca.Function(f"reset_{d.name}{'_locked' if locked else ''}", [q, dq], [qp, dqp],
                        ["q", "dq_minus"],
                        ["q_plus", "dq_plus"])
        return Reset(d.reset.impact, d.reset.relabel, d.reset.reframe, f, imp)

    def describe(self) -> list[str]:
        """One line per domain: contact, guard, reset."""
        return [f"{d.index}: {d.name} [{d.contact.kind}: {', '.join(d.contact.row_names)}] "
                f"until {d.guard.describe()}; then {d.reset.describe()} -> "
                f"{self.domains[d.next_index].name}" for d in self.domains]
