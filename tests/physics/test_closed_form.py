"""Closed-form cases: a pinned pendulum and a free body."""

import math

import numpy as np

from gaitopt.model import build_model, parse_model_spec
from gaitopt.numeric import call

PENDULUM = {
    "format": "gaitopt-model/1", "name": "pendulum",
    "gravity": {"value": 9.81, "unit": "m/s^2", "source": "assumed: test"},
    "ground_slope": {"value": 0.0, "unit": "rad", "source": "assumed: test"},
    "base": {"link": "rod", "type": "pinned", "coordinates": ["theta"]},
    "links": {"rod": {
        "mass": {"value": 2.0, "unit": "kg", "source": "assumed: test"},
        "inertia": {"value": 0.3, "unit": "kg*m^2", "source": "assumed: test"},
        "length": {"value": 1.0, "unit": "m", "source": "assumed: test"},
        "com": {"value": [0.0, -0.7], "unit": "m", "source": "assumed: test"},
        "points": {"tip": {"value": [0.0, -1.0], "unit": "m", "source": "assumed: test"}}}},
    "inputs": {"robot": [], "human": []},
    "contacts": {"tip": {"kind": "point_foot",
                         "constraints": [{"point": "tip", "axes": ["x", "y"]}]}},
    "domains": [{"name": "swing", "contact": "tip",
                 "guard": {"kind": "point_height", "point": "tip"}, "reset": {}}],
}


def test_pinned_pendulum_closed_form():
    m = build_model(parse_model_spec(PENDULUM))
    for th in (-1.0, 0.2, 2.5):
        M = call(m.mass_matrix, [th])
        assert math.isclose(float(M), 0.3 + 2.0 * 0.7**2, rel_tol=1e-12)
        N = call(m.gravity_vector, [th])
        assert math.isclose(float(N), 2.0 * 9.81 * 0.7 * math.sin(th), rel_tol=1e-12,
                            abs_tol=1e-12)
        assert math.isclose(float(call(m.bias, [th], [3.0])), float(N), rel_tol=1e-12)
        np.testing.assert_allclose(call(m.point_position("tip"), [th]),
                                   [math.sin(th), -math.cos(th)], atol=1e-12)


def test_free_body_mass_matrix_is_diagonal():
    spec = dict(PENDULUM)
    spec["base"] = {"link": "rod", "type": "floating", "coordinates": ["x", "y", "pitch"]}
    m = build_model(parse_model_spec(spec))
    q = [0.3, -0.2, 0.0]
    M = call(m.mass_matrix, q)
    # frame at the pivot, COM 0.7 m below it: the floating-base M of a single rigid body
    expected = np.array([[2.0, 0.0, 2.0 * 0.7], [0.0, 2.0, 0.0],
                         [2.0 * 0.7, 0.0, 0.3 + 2.0 * 0.49]])
    np.testing.assert_allclose(M, expected, atol=1e-12)
    # centroidal momentum matrix of one body: linear rows m J_c, angular row I e_pitch
    AG = call(m.centroidal_momentum_matrix, q)
    np.testing.assert_allclose(AG, [[2.0, 0.0, 1.4], [0.0, 2.0, 0.0], [0.0, 0.0, 0.3]],
                               atol=1e-12)
