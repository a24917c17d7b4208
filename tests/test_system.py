"""MixedSystem structure checks and the assumption checks of later design steps."""

import numpy as np
import pytest

from thermobeam import MixedSystem, ParameterError


def base(**kw):
    args = {"eps1": 0.8, "eps2": 1.25, "kappa0": 0.4, "q0": 1.1, "q1": 0.9,
            "A": [[0, 1], [1, -0.5]], "B": [[0], [1]], "C": [[1, 0.5]], "p2": [[0.7, -0.3]],
            "q": [[1, 0.5]], "Ad": [[0, np.pi], [-np.pi, 0]]}
    args.update(kw)
    return MixedSystem(**args)


def test_defaults_are_zero_and_shapes_follow_the_paper():
    s = base(c1=lambda x: 0.8 + 0.4 * x, D1=lambda x: np.stack([0.2 * x, -0.1 + 0 * x], -1))
    x = np.linspace(0, 1, 5)
    assert s.n == 2 and s.m == 2
    assert s.c2(x).shape == (5,) and not s.c2(x).any()
    assert s.c1(x) == pytest.approx(0.8 + 0.4 * x)
    assert s.D1(x).shape == (5, 2) and s.D2(x).shape == (5, 2) and s.G1(x).shape == (5, 2)
    assert s.f23(x[:, None], x[None, :]).shape == (5, 5)
    assert s.B.shape == (2, 1) and s.C.shape == (1, 2) and s.q.shape == (1, 2)


@pytest.mark.parametrize("kw, parameter", [
    ({"eps1": 0.0}, "eps1"), ({"eps2": -1.0}, "eps2"), ({"kappa0": 0}, "kappa0"),
    ({"q1": 0.0}, "q1"), ({"eps1": np.nan}, "eps1"),
    ({"B": [[0, 1]]}, "B"), ({"C": [[1, 0.5, 2]]}, "C"), ({"A": [[1, 2, 3]]}, "A"),
    ({"q": [[1, np.nan]]}, "q"), ({"Ad": [[0, 1]]}, "Ad"), ({"p2": [1.0]}, "p2"),
    ({"c1": lambda x: np.log(x - 2)}, "c1"),  # NaN on [0, 1]
    ({"D2": lambda x: np.ones((x.size, 3))}, "D2"),  # wrong row length (n = 2)
    ({"f12": lambda x, y: 1 / (x - y)}, "f12"),  # inf on the diagonal
    ({"mu1": "abc"}, "mu1"),
    # complex values are refused, not truncated; strings and bools are not numbers
    ({"q0": 1 + 0j}, "q0"), ({"c0": np.complex128(0.5)}, "c0"), ({"eps1": True}, "eps1"),
    ({"q1": "0.9"}, "q1"), ({"A": [[0, 1j], [1, -0.5]]}, "A"), ({"Ad": [[True]]}, "Ad"),
    ({"B": [[0], [1 + 0j]]}, "B"), ({"D1": [0.1, 2j]}, "D1"), ({"f13": 0.5j}, "f13"),
    ({"c1": lambda x: (1 + 1j) * x}, "c1"), ({"c2": lambda x: x + 0j}, "c2"),
    ({"G2": lambda x: np.ones(x.shape + (2,)) * 1j}, "G2"),
    ({"f21": lambda x, y: (x - y) + 0j}, "f21"),
    ({"g1": lambda x: "abc"}, "g1"), ({"g2": lambda x: x > 0.5}, "g2"),
    ({"mu2": lambda x: None}, "mu2"), ({"f11": lambda x, y: [[1, 2], [3]]}, "f11"),
    # wrong shapes from callables
    ({"f22": lambda x, y: x[:2]}, "f22"), ({"c1": lambda x: np.ones(x.shape + (2,))}, "c1"),
    ({"G1": lambda x: np.ones(x.shape + (3,))}, "G1"),
    ({"D2": lambda x: np.column_stack([x, x])}, "D2"),  # fine for 1-D x only
])
def test_bad_input_names_the_parameter(kw, parameter):
    with pytest.raises(ParameterError) as info:
        base(**kw)
    assert info.value.parameter == parameter
    assert parameter in str(info.value)


def test_design_assumptions_are_checked_only_on_request():
    s = base(B=[[0], [0]])  # may be built ...
    with pytest.raises(ParameterError, match=r"\(A, B\).*controllable"):
        s.require_controllable()  # ... but pole placement refuses it
    base().require_controllable()
    base().require_observable()
    with pytest.raises(ParameterError, match=r"\(A, C\).*observable"):
        base(C=[[0, 0]]).require_observable()
    with pytest.raises(ParameterError, match=r"\(Ad, q\).*observable"):
        base(q=[[0, 0]]).require_observable()
    base().require_assumption1()
    with pytest.raises(ParameterError, match="imaginary axis"):
        base(Ad=[[-1, 0], [0, 0]]).require_assumption1()
    with pytest.raises(ParameterError, match="diagonalisable"):
        base(Ad=[[0, 1], [0, 0]]).require_assumption1()


def test_a_callable_that_turns_complex_later_is_refused_at_that_call():
    # the probe passes (17 and 289 points); every later call is checked as well
    s = base(c1=lambda x: x + 0j if x.size > 1000 else 0.5 + x)
    with pytest.raises(ParameterError, match="complex") as info:
        s.c1(np.linspace(0, 1, 1001))
    assert info.value.parameter == "c1"


def test_constants_and_equal_callables_are_accepted_as_before():
    s = base(q0=np.float32(1.5), c0=np.int64(2), A=np.array([[0, 1], [1, -0.5]]),
             c1=lambda x: 1, D1=lambda x: [0.2, -0.1])
    x = np.linspace(0, 1, 4)
    assert s.q0 == 1.5 and s.c0 == 2.0 and s.A.dtype == float
    assert np.array_equal(s.c1(x), np.ones(4))
    assert s.D1(x).shape == (4, 2)
