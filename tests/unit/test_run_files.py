"""Every shipped run file loads strictly, and its problem and NLP can be built."""

from pathlib import Path

import pytest

from gaitopt.collocation.problem import GaitProblem
from gaitopt.collocation.transcription import GaitNLP
from gaitopt.errors import ConfigError
from gaitopt.model import load_model
from gaitopt.runconfig import load_run_config

ROOT = Path(__file__).resolve().parents[2]
RUNS = sorted((ROOT / "configs" / "runs").glob("*.yaml"))


def test_the_shipped_runs_exist():
    assert {p.stem for p in RUNS} >= {"rabbit", "exo_flatfoot", "exo8"}


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.stem)
def test_run_file_loads_and_builds(path):
    cfg = load_run_config(path)
    model = load_model(cfg.model_path(path))
    nlp = GaitNLP(GaitProblem(model, cfg, path), cfg.transcription.method,
                  cfg.transcription.dynamics)
    assert nlp.n_x > 0 and nlp.n_g > 0


def test_bad_run_files(tmp_path):
    good = (ROOT / "configs" / "runs" / "rabbit.yaml").read_text()
    cases = {
        "unknown key": (good.replace("gait:\n", "gait:\n  colour: red\n", 1), "gait.colour"),
        "wrong type": (good.replace("n_intervals: 25", "n_intervals: many"),
                       "transcription.n_intervals"),
        "bad speeds": (good.replace("speeds_mps: [0.15,", "speeds_mps: [0.35,"), "library"),
    }
    for label, (text, key) in cases.items():
        p = tmp_path / f"{label.replace(' ', '_')}.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_run_config(p)
        assert any(k.startswith(key) for k in info.value.keys), (label, info.value.keys)
        assert str(p) in str(info.value)


def test_joint_limit_margin_and_swing_floor_tighten_the_nlp():
    import numpy as np

    path = ROOT / "tests" / "data" / "rabbit_small.yaml"
    base = load_run_config(path)
    tight = load_run_config(path, overrides=["gait.joint_limit_margin_rad=0.05",
                                             "gait.swing_floor_m=0.02"])
    model = load_model(base.model_path(path))
    a = GaitNLP(GaitProblem(model, base, path), "hermite_simpson")
    b = GaitNLP(GaitProblem(model, tight, path), "hermite_simpson")
    nb = len(model.spec.base.coordinates)
    qa, qb = a.layout["d0.q"], b.layout["d0.q"]
    np.testing.assert_allclose(qb.lb[nb:], qa.lb[nb:] + 0.05)
    np.testing.assert_allclose(qb.ub[nb:], qa.ub[nb:] - 0.05)
    la, lb_ = a.constraints.lower(), b.constraints.lower()
    assert np.sum(lb_ == 0.02) > 0 and np.sum(la == 0.02) == 0
