"""M, h, A_G and the COM agree with pinocchio built independently from the same model file."""

import numpy as np
import pytest

from conftest import random_state
from gaitopt.numeric import call

pin = pytest.importorskip("pinocchio")
from pinocchio_reference import PinocchioReference  # noqa: E402


def test_agrees_with_pinocchio(model, rng):
    ref = PinocchioReference(model.spec)
    assert ref.model.nv == model.n_q
    for _ in range(5):
        q, dq = random_state(model, rng, scale_q=np.pi, scale_dq=3.0)
        np.testing.assert_allclose(call(model.mass_matrix, q), ref.mass_matrix(q), atol=1e-9,
                                   rtol=0)
        np.testing.assert_allclose(call(model.bias, q, dq), ref.bias(q, dq), atol=1e-9, rtol=0)
        np.testing.assert_allclose(call(model.centroidal_momentum_matrix, q),
                                   ref.centroidal_momentum_matrix(q), atol=1e-9, rtol=0)
        np.testing.assert_allclose(call(model.com_position, q), ref.com(q), atol=1e-12)


def test_reference_is_not_trivially_equal(model, rng):
    """The comparison has teeth: perturbing one mass in the reference breaks agreement."""
    spec = model.spec
    ln = spec.joint_links[0]
    link = spec.links[ln]
    heavier = link.model_copy(update={"mass": link.mass.model_copy(
        update={"value": link.mass.value * 1.01})})
    links = dict(spec.links)
    links[ln] = heavier
    ref = PinocchioReference(spec.model_copy(update={"links": links}))
    q, _ = random_state(model, rng)
    assert np.abs(call(model.mass_matrix, q) - ref.mass_matrix(q)).max() > 1e-4
