"""Closed loop of the human-exoskeleton model (exo_flatfoot): the centralised controller with the
human's posture outputs, the decentralised controller of Sec. V, and speed regulation through
torso lean (Sec. IV). CasADi's VM is used (compiled=False) so the tests compile nothing."""

import json
from pathlib import Path

import numpy as np
import pytest

from gaitopt.library.interpolate import GaitLibrary
from gaitopt.library.io import read_library
from gaitopt.model import load_model
from gaitopt.verify.controller import Gains
from gaitopt.verify.regulate import regulate
from gaitopt.verify.simulate import HybridSimulator, Limits

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def setup():
    lib = read_library(ROOT / "gait_library" / "exo_flatfoot.h5")
    model = load_model(ROOT / "configs" / "models" / "exo_flatfoot.yaml")
    mu = json.loads(lib.config_json)["gait"]["friction_coefficient"]
    return model, lib, Limits(friction_coefficient=float(mu))


@pytest.mark.parametrize("decentralized", [False, True])
def test_the_closed_loop_walks_the_library_gait(setup, decentralized):
    model, lib, limits = setup
    gait = lib.gaits[1]
    sim = HybridSimulator(model, gait, limits=limits, compiled=False,
                          decentralized=decentralized)
    r = sim.run(steps=2)
    assert not r.fell, r.reason
    for T in r.step_times:
        assert T == pytest.approx(gait.step_duration, rel=2e-3)
    # the library gait keeps the human rigid through impacts, the simulated human is free:
    # its joints move by less than a milliradian and the orbit is kept to ~1e-3
    assert np.max(np.abs(r.x_minus[-1] - gait.x_minus)) < 2e-3
    hum = [model.coordinates.index(j) for j in model.human_joints]
    assert np.max(np.abs(np.concatenate([s.x[hum] for s in r.segments], axis=1))) < 1e-3


def test_decentralised_controllers_see_only_their_own_states(setup):
    """Perturb the human torso: the exoskeleton controller (which assumes the human on the
    orbit) and the centralised one apply different exoskeleton torques at that state."""
    model, lib, limits = setup
    gait = lib.gaits[1]
    x = np.array(gait.x_plus)
    x[model.coordinates.index("torso_pitch")] += 0.05
    outs = []
    for dec in (False, True):
        sim = HybridSimulator(model, gait, limits=limits, compiled=False, decentralized=dec)
        u, lam, v = (np.asarray(o).reshape(-1) for o in sim._outputs[0](x, sim.params[0]))
        outs.append((u, v))
    assert np.max(np.abs(outs[0][0] - outs[1][0])) > 1e-3


def test_speed_regulation_reaches_the_requested_speeds(setup):
    model, lib, limits = setup
    glib = GaitLibrary(lib.gaits)
    # eps = 10 1/s: with eps = 20 the gait switches push the COP out of the sole (measured)
    res = regulate(model, glib, [(0.15, 2), (0.25, 10)], gains=Gains(eps=10.0), limits=limits,
                   compiled=False, keep_segments=False)
    assert not res.fell, res.reason
    final = res.steps[-1]
    assert final.average_speed == pytest.approx(0.25, abs=0.02)
    assert all(s.cop_margin > 0 for s in res.steps)        # ZMP inside the sole
    assert all(s.friction_ratio < 1 for s in res.steps)    # inside the friction cone
    # the user leaned forward to speed up
    assert max(abs(s.torso_desired) for s in res.steps) > np.deg2rad(0.5)


def test_flat_foot_gait_poincare_map(setup):
    """The stance foot keeps the angle it landed with: the chart carries that angle (dimension
    2 (n - n_c) - 1 + 1); the 0.20 m/s gait is then locally exponentially stable, as a 12-step
    simulation also shows (its x^- settles instead of alternating)."""
    from gaitopt.verify.poincare import analyse

    model, lib, limits = setup
    gait = lib.gaits[3]
    res = analyse(HybridSimulator(model, gait, limits=limits, compiled=False))
    assert res.jacobian.shape == (2 * (model.n_q - 3),) * 2
    assert res.residual < 1e-8
    assert res.stable and res.spectral_radius > 0.1


def test_ramp_start_state_stands_on_the_ramp(setup):
    from gaitopt.config import parse_yaml
    from gaitopt.numeric import call
    from gaitopt.verify.trajectory import on_ramp

    _, lib, _ = setup
    gait = lib.gaits[3]
    slope = np.deg2rad(5.0)
    model, g, x0 = on_ramp(parse_yaml(lib.model_yaml, "lib"), gait, slope)
    n = model.n_q
    c = model.hybrid[0].contact
    a = np.atleast_1d(call(c.constraint, x0[:n]))
    for i, row in enumerate(c.row_names):
        assert a[i] == pytest.approx(slope if row.endswith(".angle") else 0.0, abs=1e-10)
    assert np.max(np.abs(np.atleast_2d(call(c.A, x0[:n])) @ x0[n:])) < 1e-10
    # the pelvis stays as designed; the swing-foot angle output is turned by the slope
    ip = model.coordinates.index("pelvis_pitch")
    assert x0[ip] == pytest.approx(gait.x_plus[ip], abs=1e-12)
    j = gait.domains[0].outputs.index("swing_foot.angle")
    np.testing.assert_allclose(g.domains[0].alpha[j], gait.domains[0].alpha[j] + slope)
    assert g.slope == slope and gait.slope == 0.0


def test_exo8_closed_loop_walks_its_three_domains():
    """exo8's human inputs act on the exoskeleton's own joints (same B): they are not a second
    controlled subsystem, and the heel -> flat -> toe sequence is walked with the gait's timing."""
    lib = read_library(ROOT / "gait_library" / "exo8.h5")
    model = load_model(ROOT / "configs" / "models" / "exo8.yaml")
    mu = json.loads(lib.config_json)["gait"]["friction_coefficient"]
    gait = lib.gaits[1]
    sim = HybridSimulator(model, gait, limits=Limits(friction_coefficient=float(mu)),
                          compiled=False)
    assert not sim.controllers[0].human_outputs
    r = sim.run(steps=1)
    assert not r.fell, r.reason
    assert [s.domain for s in r.segments] == [d.name for d in gait.domains]
    for seg, d in zip(r.segments, gait.domains):
        assert seg.t[-1] - seg.t[0] == pytest.approx(d.duration, abs=2e-3)
    with pytest.raises(ValueError, match="human's own"):
        HybridSimulator(model, gait, limits=Limits(friction_coefficient=float(mu)),
                        compiled=False, decentralized=True)
