"""``gaitopt simulate``: a closed-loop run of a library (or interpolated) gait, written to HDF5,
drawn as figures and animated.

Figures: phase portraits (each coordinate against its rate), the virtual-constraint outputs y2
over time (their convergence to zero after a perturbation), the average hip speed of every step,
the robot torques and the contact forces with the friction cone. The animation (GIF, or MP4 when
ffmpeg is installed) draws the walker in the world frame: the frame changes of the resets are
accumulated step after step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from gaitopt.errors import ConfigError
from gaitopt.numeric import call

TRAJECTORY_FORMAT = "gaitopt-trajectory"
TRAJECTORY_SCHEMA = 1


def parse_perturbation(model, text: str | None) -> np.ndarray:
    """``q.<coordinate>=delta`` (m or rad) and ``dq.<coordinate>=delta`` (m/s or rad/s) pairs,
    comma-separated, as a (2 n_q,) state increment."""
    n = model.n_q
    dx = np.zeros(2 * n)
    if not text:
        return dx
    for item in [t.strip() for t in text.split(",") if t.strip()]:
        key, _, val = item.partition("=")
        kind, _, name = key.strip().partition(".")
        allowed = ", ".join([f"q.{c}" for c in model.coordinates]
                            + [f"dq.{c}" for c in model.coordinates])
        if kind not in ("q", "dq") or name not in model.coordinates or not val:
            raise ConfigError.single("--perturb", key.strip(), "not a coordinate perturbation",
                                     value=item, allowed=allowed + " (as key=delta)")
        try:
            delta = float(val)
        except ValueError:
            raise ConfigError.single("--perturb", key.strip(), "not a number", value=val,
                                     allowed="a number (SI units)") from None
        dx[model.coordinates.index(name) + (n if kind == "dq" else 0)] += delta
    return dx


def project_to_contact(model, domain, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """Move the base coordinates and rates of ``x`` so the contact of ``domain`` holds as in
    ``x_ref`` (positions) and its velocity constraint A dq = 0 (a perturbed joint angle then
    keeps the stance foot on the ground instead of lifting it)."""
    c = domain.contact
    if model.spec.base.type != "floating" or c.n_c > 3:
        return x
    return c.project(x, np.atleast_1d(call(c.constraint, x_ref[:model.n_q])))


@dataclass
class WorldTrack:
    """Per segment, the world offset (2,) of its frame; per step the average hip speed."""

    offsets: list[np.ndarray]
    hip_speed: np.ndarray        # (steps,) m/s
    step_length: np.ndarray      # (steps,) m, hip travel per step


def world_track(model, gait, result) -> WorldTrack:
    n = model.n_q
    hip = gait.domains[0].phase_point
    P_hip = model.point_position(hip)
    offsets, off = [], np.zeros(2)
    n_dom = len(model.hybrid)
    speeds, lengths = [], []
    start_hip = None
    for j, seg in enumerate(result.segments):
        i = j % n_dom
        offsets.append(off.copy())
        if i == 0:
            start_hip = off + np.asarray(call(P_hip, seg.x[:n, 0])).reshape(-1)
        r = model.hybrid[i].reset
        q_end = seg.x[:n, -1]
        complete = j < len(result.segments) - 1 or not result.fell
        if i == n_dom - 1 and complete:
            end_hip = off + np.asarray(call(P_hip, q_end)).reshape(-1)
            lengths.append(float(end_hip[0] - start_hip[0]))
            k = len(speeds)
            speeds.append(lengths[-1] / result.step_times[k] if k < len(result.step_times)
                          else np.nan)
        if r.reframe is not None:
            qp = q_end
            if r.relabel:
                qp = np.asarray(call(model.relabel, q_end, seg.x[n:, -1])[0]).reshape(-1)
            off = off + np.asarray(call(model.point_position(r.reframe), qp)).reshape(-1)
    return WorldTrack(offsets, np.array(speeds), np.array(lengths))


def write_trajectory(path, model, gait, result, meta: dict) -> Path:
    """HDF5 file: ``/segments/<k>`` with t (s), q, dq, u (N*m), lambda (N, N*m), domain name;
    ``/steps`` with step_time (s), hip_speed (m/s); attributes format, schema, model, fell,
    reason and ``meta``. Written to a temporary file and renamed (atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = model.n_q
    track = world_track(model, gait, result)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = TRAJECTORY_FORMAT
        f.attrs["schema_version"] = TRAJECTORY_SCHEMA
        f.attrs["model_name"] = model.name
        f.attrs["model_hash"] = model.hash
        f.attrs["coordinates"] = ",".join(model.coordinates)
        f.attrs["robot_inputs"] = ",".join(model.robot_joints)
        f.attrs["completed_steps"] = result.completed_steps
        f.attrs["fell"] = bool(result.fell)
        f.attrs["reason"] = result.reason
        for k, v in meta.items():
            f.attrs[k] = v
        segs = f.create_group("segments")
        for k, (seg, off) in enumerate(zip(result.segments, track.offsets)):
            g = segs.create_group(str(k))
            g.attrs["domain"] = seg.domain
            g.attrs["world_offset_m"] = off
            for name, arr, unit in (("t", seg.t, "s"), ("q", seg.x[:n], "m|rad"),
                                    ("dq", seg.x[n:], "m/s|rad/s"), ("u", seg.u, "N*m"),
                                    ("lambda", seg.lam, "N|N*m")):
                ds = g.create_dataset(name, data=np.asarray(arr, float))
                ds.attrs["unit"] = unit
        st = f.create_group("steps")
        st.create_dataset("step_time", data=np.asarray(result.step_times, float))
        st.create_dataset("hip_speed", data=track.hip_speed)
        st.create_dataset("hip_travel", data=track.step_length)
        st["step_time"].attrs["unit"] = "s"
        st["hip_speed"].attrs["unit"] = "m/s"
        st["hip_travel"].attrs["unit"] = "m"
        f.attrs["complete"] = True
    os.replace(tmp, path)
    return path


def plot_simulation(model, gait, result, sim, stem) -> list[Path]:
    """``<stem>_phase.png``, ``_outputs.png``, ``_speed.png``, ``_torques.png``,
    ``_contact.png``."""
    import matplotlib.pyplot as plt

    from gaitopt.viz import style

    stem = Path(stem)
    n = model.n_q
    nb = len(model.spec.base.coordinates)
    paths = []
    segs = result.segments
    # phase portraits of the joint coordinates (and the base angle)
    idx = list(range(nb - 1 if model.spec.base.type == "floating" else 0, n))
    cols = min(3, len(idx))
    rows = int(np.ceil(len(idx) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), dpi=110, squeeze=False)
    cmap = plt.get_cmap("viridis")
    n_seg = max(len(segs), 1)
    for a, i in zip(axes.flat, idx):
        for k, seg in enumerate(segs):
            a.plot(seg.x[i], seg.x[n + i], color=cmap(k / n_seg), lw=1)
        d0 = gait.domains
        for d in d0:
            a.plot(d.q[i], d.dq[i], "k--", lw=0.8)
        a.set_xlabel(f"{model.coordinates[i]} (rad)")
        a.set_ylabel("rate (rad/s)")
        a.grid(alpha=0.3)
    for a in list(axes.flat)[len(idx):]:
        a.axis("off")
    fig.suptitle("Phase portraits (colour: time; dashed: the library gait)")
    paths.append(_save(fig, stem, "phase"))
    # outputs
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    names = gait.domains[0].outputs
    for k, seg in enumerate(segs):
        i = k % len(model.hybrid)
        d = gait.domains[i]
        outs = sim.controllers[i].outs
        Y = np.column_stack([np.asarray(outs.y2(x[:n], d.alpha, d.beta)).reshape(-1)
                             for x in seg.x.T]) if seg.x.shape[1] else np.zeros((len(names), 0))
        for j in range(Y.shape[0]):
            ax.plot(seg.t, Y[j], color=plt.get_cmap("tab10")(j), lw=1,
                    label=d.outputs[j] if k == 0 else None)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("y2 (rad)")
    ax.set_title("Virtual-constraint outputs")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, stem, "outputs"))
    # hip speed per step
    track = world_track(model, gait, result)
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=110)
    if track.hip_speed.size:
        ax.plot(np.arange(1, track.hip_speed.size + 1), track.hip_speed, "o-",
                color=style.STANCE, label="closed loop")
    ax.axhline(gait.speed_target, color="k", ls="--", lw=1, label="gait")
    ax.set_xlabel("step")
    ax.set_ylabel("average hip speed (m/s)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, stem, "speed"))
    # torques
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    for k, seg in enumerate(segs):
        for j in range(seg.u.shape[0]):
            ax.plot(seg.t, seg.u[j], color=plt.get_cmap("tab10")(j), lw=1,
                    label=model.robot_joints[j] if k == 0 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, stem, "torques"))
    # contact forces
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    mu = sim.limits.friction_coefficient
    s, c = np.sin(gait.slope), np.cos(gait.slope)
    for k, seg in enumerate(segs):
        i = k % len(model.hybrid)
        con = model.hybrid[i].contact
        ix = con.row_names.index(f"{con.point}.x")
        iy = con.row_names.index(f"{con.point}.y")
        Fx, Fy = seg.lam[ix], seg.lam[iy]
        Fn, Ft = -s * Fx + c * Fy, c * Fx + s * Fy
        ax.plot(seg.t, Fn, color=style.STANCE, lw=1.2, label="normal" if k == 0 else None)
        ax.plot(seg.t, Ft, color=style.SWING, lw=1.2, label="tangential" if k == 0 else None)
        ax.fill_between(seg.t, -mu * Fn, mu * Fn, color="0.85",
                        label=f"friction cone, mu={mu:g}" if k == 0 else None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ground force (N)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, stem, "contact"))
    return paths


def animate(model, gait, result, path, fps: int = 25) -> Path:
    """GIF (or MP4 if ``path`` ends in .mp4 and ffmpeg is available) of the walker."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    from gaitopt.viz.model_plot import draw_model

    path = Path(path)
    n = model.n_q
    floating = model.spec.base.type == "floating"
    track = world_track(model, gait, result)
    frames = []
    t_next = 0.0
    for seg, off in zip(result.segments, track.offsets):
        for j, t in enumerate(seg.t):
            if t + 1e-12 >= t_next:
                q = seg.x[:n, j].copy()
                if floating:
                    q[0] += off[0]
                    q[1] += off[1]
                frames.append((t, q))
                t_next = t + 1.0 / fps
    if not frames:
        raise ValueError("nothing to animate: the run has no states")
    xs = []
    for _, q in frames:
        P = np.asarray(call(model.points_position, q)).reshape(2, -1)
        xs.append((P[0].min(), P[0].max()))
    lo, hi = min(x[0] for x in xs) - 0.3, max(x[1] for x in xs) + 0.3
    P0 = np.asarray(call(model.points_position, frames[0][1])).reshape(2, -1)
    height = float(P0[1].max() - P0[1].min()) + 0.3
    fig, ax = plt.subplots(figsize=(8, 8 * height / max(hi - lo, 1e-3) * 0.9 + 1), dpi=80)

    def draw(k):
        ax.clear()
        t, q = frames[k]
        ax.plot([lo, hi], [np.tan(gait.slope) * lo, np.tan(gait.slope) * hi], color="#8c6d46",
                lw=2)
        draw_model(model, q, ax, labels=False)
        ax.set_xlim(lo, hi)
        ax.set_ylim(-0.1, height)
        ax.set_aspect("equal")
        ax.set_title(f"{model.name}  v={gait.speed_target:.2f} m/s  t={t:5.2f} s")
        ax.axis("off")

    anim = animation.FuncAnimation(fig, draw, frames=len(frames))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    if path.suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            plt.close(fig)
            raise ConfigError.single("--animation", "", "MP4 needs ffmpeg on the PATH",
                                     value=str(path), allowed="a .gif path, or install ffmpeg")
        anim.save(tmp, writer=animation.FFMpegWriter(fps=fps))
    else:
        anim.save(tmp, writer=animation.PillowWriter(fps=fps))
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _save(fig, stem: Path, what: str) -> Path:
    from gaitopt.viz import style

    p = stem.with_name(f"{stem.name}_{what}.png")
    fig.tight_layout()
    style.save(fig, p)
    return p


def ramp_model(model_data: dict, slope: float, source=None):
    """The model of ``model_data`` (the parsed model YAML) on a ground of ``slope`` rad
    (positive uphill in +x)."""
    import copy

    from gaitopt.model import build_model, parse_model_spec

    data = copy.deepcopy(model_data)
    data["ground_slope"] = {"value": float(slope), "unit": "rad",
                            "source": "assumed: the ramp of a gaitopt simulate/regulate run"}
    return build_model(parse_model_spec(data, source))


def model_on_ground(model_data: dict, slope: float, source=None):
    """The model of ``model_data`` on a ground of ``slope`` rad: the file's own model when that
    is its ground (so the flows compiled and cached under its hash are shared), else
    :func:`ramp_model`. Built once either way."""
    from gaitopt.model import build_model, parse_model_spec

    spec = parse_model_spec(model_data, source)
    if abs(spec.ground_slope.rad - float(slope)) <= 1e-12:
        return build_model(spec)
    return ramp_model(model_data, slope, source)


def turned_gait(model, gait, slope: float):
    """A copy of ``gait`` (designed for a ground of slope ``gait.slope``, usually flat) for a
    ground of ``slope`` rad: its foot-angle outputs (``<foot>.angle``, world-frame pitch in rad)
    turned by ``slope - gait.slope``, so the exoskeleton, sensing the slope, keeps the swing foot
    parallel to the ground — the only change of Sec. VI-D of the HZD exoskeleton paper; the other
    outputs are unchanged."""
    import copy

    g = copy.deepcopy(gait)
    turn = float(slope) - float(gait.slope)
    g.slope = float(slope)
    feet = {c.angle_link for c in model.contacts.values() if c.angle_link}
    for d in g.domains:
        for j, name in enumerate(d.outputs):
            if name.endswith(".angle") and name[:-6] in feet:
                d.alpha[j] = d.alpha[j] + turn
    return g


def ramp_start(model, turned, flat) -> np.ndarray:
    """The start state (2 n_q,) of the ``turned`` gait (:func:`turned_gait`) on ``model``'s
    ramp: the stance contact held on the ramp at the origin, y2 = 0, the human joints at the
    gait's posture and the phase s = 0 (n_q equations for n_q coordinates, Newton from the
    ``flat`` gait's start state), then dy2/dt = 0, the contact's velocity zero and the flat
    gait's start phase rate (linear in dq)."""
    import casadi as ca

    from gaitopt.verify.controller import DomainController

    n = model.n_q
    d0, dom = turned.domains[0], model.hybrid[0]
    c = dom.contact
    ctl = DomainController(model, dom, d0.outputs, d0.alpha.shape[1] - 1, d0.velocity_output,
                           d0.phase_point, d0.stance_point)
    outs = ctl.outs
    hum = [model.coordinates.index(j) for j in model.human_joints] if ctl.human_outputs else []
    x_flat = np.array(flat.x_plus, float)
    # the contact's targets on the ramp: the stance point at the origin, a foot angle = slope
    a_ref = np.atleast_1d(call(c.constraint, x_flat[:n])).astype(float)
    for i, row in enumerate(c.row_names):
        a_ref[i] = model.slope if row.endswith(".angle") else 0.0
    q = ca.SX.sym("q", n)
    dq = ca.SX.sym("dq", n)
    pos = ca.vertcat(outs.y2(q, d0.alpha, d0.beta), *[q[i] - x_flat[i] for i in hum],
                     c.constraint(q) - a_ref, outs.theta(q) - d0.beta[0])
    vel = ca.vertcat(outs.dy2(q, dq, d0.alpha, d0.beta), *[dq[i] - x_flat[n + i] for i in hum],
                     c.A(q) @ dq, outs.dtheta(q, dq) - float(call(outs.dtheta, x_flat[:n],
                                                                  x_flat[n:])))
    if pos.shape[0] != n:
        raise ValueError(f"{model.name}: {pos.shape[0]} start conditions for {n} coordinates; "
                         "the ramp start needs one output per actuated input")
    F = ca.Function("F", [q], [pos, ca.jacobian(pos, q)])
    qk = x_flat[:n].copy()
    for _ in range(50):
        r, J = (np.asarray(v, float) for v in F(qk))
        r = r.reshape(-1)
        if np.max(np.abs(r)) < 1e-12:
            break
        qk -= np.linalg.solve(J, r)
    else:
        raise RuntimeError("the ramp start state did not converge "
                           f"(residual {np.max(np.abs(r)):.1e})")
    V = ca.Function("V", [q, dq], [ca.jacobian(vel, dq), ca.substitute(vel, dq, ca.DM.zeros(n))])
    Jv, v0 = (np.asarray(v, float) for v in V(qk, np.zeros(n)))
    dqk = np.linalg.solve(Jv, -v0.reshape(-1))
    return np.concatenate([qk, dqk])


def on_ramp(model_data: dict, gait, slope: float, source=None):
    """(model, gait, x0): the model on a ground of ``slope`` rad (:func:`ramp_model`), ``gait``
    with its foot-angle outputs turned by the slope (:func:`turned_gait`) and its start state on
    the ramp (:func:`ramp_start`)."""
    model = ramp_model(model_data, slope, source)
    g = turned_gait(model, gait, slope)
    return model, g, ramp_start(model, g, gait)
