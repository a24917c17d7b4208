"""MixedSystem structure checks and the assumption checks of later design steps."""

import numpy as np
import pytest

from thermobeam import MixedSystem, ParameterError


def base(**kw):
    args = dict(eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.1, q1=0.9, A=[[0, 1], [1, -0.5]],
                B=[[0], [1]], C=[[1, 0.5]], p2=[[0.7, -0.3]], q=[[1, 0.5]],
                Ad=[[0, np.pi], [-np.pi, 0]])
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
    (dict(eps1=0.0), "eps1"), (dict(eps2=-1.0), "eps2"), (dict(kappa0=0), "kappa0"),
    (dict(q1=0.0), "q1"), (dict(eps1=np.nan), "eps1"),
    (dict(B=[[0, 1]]), "B"), (dict(C=[[1, 0.5, 2]]), "C"), (dict(A=[[1, 2, 3]]), "A"),
    (dict(q=[[1, np.nan]]), "q"), (dict(Ad=[[0, 1]]), "Ad"), (dict(p2=[1.0]), "p2"),
    (dict(c1=lambda x: np.log(x - 2)), "c1"),  # NaN on [0, 1]
    (dict(D2=lambda x: np.ones((x.size, 3))), "D2"),  # wrong row length (n = 2)
    (dict(f12=lambda x, y: 1 / (x - y)), "f12"),  # inf on the diagonal
    (dict(mu1="abc"), "mu1"),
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
