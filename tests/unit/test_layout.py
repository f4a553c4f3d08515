import numpy as np
import pytest

from gaitopt.collocation.layout import Constraints, Layout


def test_pack_unpack_round_trip(rng):
    lay = Layout()
    lay.add("T", 1, lb=0.1, ub=2.0, guess=0.5)
    lay.add("q", (3, 5), lb=-1, ub=1)
    lay.add("alpha", (2, 4))
    values = {"T": np.array([[0.7]]), "q": rng.uniform(-1, 1, (3, 5)),
              "alpha": rng.normal(size=(2, 4))}
    x = lay.pack(values)
    assert x.shape == (1 + 15 + 8,)
    back = lay.unpack(x)
    for k, v in values.items():
        np.testing.assert_array_equal(back[k], v)
    np.testing.assert_array_equal(lay.pack(back), x)
    assert lay.lower()[0] == 0.1 and lay.upper()[0] == 2.0
    assert lay.guess()[0] == 0.5


def test_vector_order_matches_casadi_vec():
    import casadi as ca
    lay = Layout()
    Q = lay.add("q", (2, 3))
    vals = np.arange(6.0).reshape(2, 3)
    x = lay.pack({"q": vals})
    f = ca.Function("f", [lay.vector()], [Q])
    np.testing.assert_array_equal(np.array(f(x)), vals)


def test_errors():
    lay = Layout()
    lay.add("a", 2)
    with pytest.raises(ValueError, match="twice"):
        lay.add("a", 2)
    with pytest.raises(ValueError, match="lower bound above upper"):
        lay.add("b", 1, lb=1, ub=0)
    with pytest.raises(ValueError, match="does not fit"):
        lay.unpack(np.zeros(3))


def test_constraint_violations_by_name():
    import casadi as ca
    G = Constraints()
    x = ca.SX.sym("x", 2)
    G.add("eq", x[0])
    G.add("ineq", x[1], lb=0.0, ub=np.inf)
    v = G.violations([0.5, -2.0])
    assert v == {"eq": 0.5, "ineq": 2.0}
