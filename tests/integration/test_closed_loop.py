"""Closed loop of a library gait under the HZD controller: simulation, falls, Poincaré map."""

from pathlib import Path

import numpy as np
import pytest

from gaitopt.library.generate import generate_library
from gaitopt.model import load_model
from gaitopt.verify.controller import Gains
from gaitopt.verify.poincare import analyse, fd_jacobian
from gaitopt.verify.simulate import HybridSimulator

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "tests" / "data" / "rabbit_small.yaml"


@pytest.fixture(scope="module")
def gait(tmp_path_factory):
    out = tmp_path_factory.mktemp("cl") / "one.h5"
    res = generate_library(RUN, out, overrides=["library.speeds_mps=[0.5]"])
    assert res.sweep.gaits
    return res.sweep.gaits[0]


@pytest.fixture(scope="module")
def model():
    return load_model(ROOT / "configs" / "models" / "rabbit.yaml")


def test_closed_loop_reproduces_the_gait(model, gait):
    r = HybridSimulator(model, gait).run(steps=2)
    assert not r.fell and r.completed_steps == 2
    for T in r.step_times:
        assert abs(T - gait.step_duration) < 1e-3 * gait.step_duration
    assert np.max(np.abs(r.x_minus[0] - gait.x_minus)) < 5e-3
    # the outputs stay on the zero dynamics along the simulated step
    sim = HybridSimulator(model, gait)
    outs = sim.controllers[0].outs
    d = gait.domains[0]
    seg = r.segments[0]
    y2 = [np.max(np.abs(np.asarray(outs.y2(x[:model.n_q], d.alpha, d.beta))))
          for x in seg.x.T]
    assert max(y2) < 2e-3


def test_a_fall_is_reported_as_a_fall(model, gait):
    r = HybridSimulator(model, gait, Gains(u_max=0.0)).run(steps=2)   # motors switched off
    assert r.fell and r.completed_steps < 2
    assert r.reason, r.reason


def test_poincare_map_of_the_gait(model, gait):
    """One dominant eigenvalue (the zero dynamics) inside the unit circle; with fast output
    gains the transverse eigenvalues are ~exp(-eps T) ~ 0; the fixed point is found."""
    res = analyse(HybridSimulator(model, gait))
    assert res.residual < 1e-8
    mags = np.sort(np.abs(res.eigenvalues))[::-1]
    assert res.jacobian.shape == (2 * (model.n_q - 2) - 1,) * 2
    assert 1e-2 < mags[0] < 1.0 and res.stable
    assert mags[1] < 1e-2


def test_finite_difference_jacobian_recovers_a_linear_map():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5)) * 0.4
    J = fd_jacobian(lambda x: A @ x, rng.normal(size=5), 1e-5)
    np.testing.assert_allclose(J, A, atol=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(J))),
                               np.sort(np.abs(np.linalg.eigvals(A))), atol=1e-8)


def test_verify_cli_writes_the_certificate_and_keeps_the_gaits(tmp_path, capsys):
    from gaitopt.cli import main
    from gaitopt.library.io import read_library

    out = tmp_path / "two.h5"
    generate_library(RUN, out, overrides=["library.speeds_mps=[0.45, 0.5]",
                                           "library.seed_speed_mps=0.5"])
    before = read_library(out)
    rc = main(["verify", str(out), "--speeds", "0.475", "--steps", "1"])
    text = capsys.readouterr().out
    assert rc == 0, text
    after = read_library(out)
    assert len(after.gaits) == 2
    for a, b in zip(before.gaits, after.gaits):
        assert np.array_equal(a.domains[0].q, b.domains[0].q)
    ver = after.verification
    assert ver is not None and {"0", "1", "2"} <= set(ver)
    assert bool(ver["2"]["interpolated"]) and ver["2"]["spectral_radius"] < 1.0
    assert (tmp_path / "two_eigenvalues.png").exists()
    assert "0.475" in text
