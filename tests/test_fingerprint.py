"""Content fingerprints of MixedSystem and the design-cache keys built on them.

Independent truths: the fingerprint's definition (equal content -> equal hash, any change of a
coefficient -> another hash), checked on systems built separately, pickled, and computed in
another interpreter with another hash seed; K from pole placement depends on A, B only, so a
change of f22 or mu1 leaves it unchanged (checked with design_K) while the kernels change."""

import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from mms import generic_test_plant_coefficients
from thermobeam import MixedSystem, ParameterError
from thermobeam.design.control import design_K
from thermobeam.model.fingerprint import design_key
from thermobeam.model.system import FINGERPRINT_X


def generic(**changes) -> MixedSystem:
    return MixedSystem(**{**generic_test_plant_coefficients(), **changes})


# module-level coefficient functions: a system made of them can be pickled
def c1_linear(x):
    return 0.8 + 0.4 * x


def f22_exp(x, y):
    return 0.25 * np.exp(-(x - y))


def D1_row(x):
    return np.stack([0.2 * x, np.full_like(x, -0.1)], axis=-1)


def picklable() -> MixedSystem:
    return MixedSystem(eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.1, q1=0.9, A=[[0, 1], [1, -0.5]],
                       B=[[0], [1]], C=[[1, 0.5]], p2=[[0.7, -0.3]], q=[[1, 0.5]],
                       Ad=[[0, np.pi], [-np.pi, 0]], c1=c1_linear, f22=f22_exp, D1=D1_row)


def test_equal_content_built_twice_has_equal_fingerprints():
    a, b = generic(), generic()  # new lambdas each time
    assert a.c1._f is not b.c1._f
    fp = a.fingerprint()
    assert fp == b.fingerprint() == a.fingerprint()
    assert len(fp) == 64 and int(fp, 16) >= 0  # sha256 hex


@pytest.mark.parametrize("changes", [
    {"f22": lambda x, y: 0.25 * np.exp(-(x - y)) + 1e-9},
    {"mu1": lambda x: 0.5 + 0.2 * x + 1e-12 * x**2},
    {"f13": lambda x, y: 0.2 * np.cos(x * y) * (1 + 1e-15 * (x > 0.99))},  # last bit near x=1
    {"G2": lambda x: np.stack([0.25 - 0.1 * x, np.full_like(x, 0.1500001)], axis=-1)},
    {"c0": 0.6 + 1e-14}, {"q0": 1.2}, {"kappa0": 0.41}, {"q": np.array([[1.0, 0.6]])},
])
def test_a_change_that_leaves_K_unchanged_changes_the_fingerprint(changes):
    a, b = generic(), generic(**changes)
    assert np.array_equal(design_K(a, poles=[-1.0, -2.0]), design_K(b, poles=[-1.0, -2.0]))
    assert a.fingerprint() != b.fingerprint()


def test_labels_are_not_content_and_equal_values_are_equal_content():
    a = generic()
    assert generic(name="other", meta={"note": 1}).fingerprint() == a.fingerprint()
    # a constant and a callable with the same values; -0.0 and 0.0; int and float
    c = MixedSystem(eps1=1, eps2=1, kappa0=1, q0=1, q1=1, A=[[0]], B=[[1]], C=[[1]], p2=[[0]],
                    q=[[1]], Ad=[[0]], c1=0.5, g1=0.0)
    d = MixedSystem(eps1=1.0, eps2=1.0, kappa0=1.0, q0=1.0, q1=1.0, A=[[-0.0]], B=[[1.0]],
                    C=[[1.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]], c1=lambda x: 0.5 + 0 * x,
                    g1=lambda x: -0.0 * x)
    assert c.fingerprint() == d.fingerprint()


def test_fingerprint_is_stable_across_pickling_and_processes():
    s = picklable()
    t = pickle.loads(pickle.dumps(s))
    assert t is not s and t.fingerprint() == s.fingerprint()
    # another interpreter, another hash seed, other object ids: the blade of the paper
    from thermobeam.model.blade import Blade

    code = "from thermobeam.model.blade import Blade; print(Blade().mixed_system().fingerprint())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONHASHSEED": "12345"}).stdout
    assert out.strip() == Blade().mixed_system().fingerprint()


def test_fingerprint_refuses_values_that_are_not_finite_at_its_probe_points():
    # finite on the constructor's 17-point probe, infinite at a Chebyshev point
    s = generic(g2=lambda x: 1.0 / (x - FINGERPRINT_X[1]))
    with pytest.raises(ParameterError, match="finite") as info:
        s.fingerprint()
    assert info.value.parameter == "g2"


def test_design_key_covers_every_parameter_and_is_canonical():
    s = generic()
    K = np.array([[-3.0, -2.5]])
    key = design_key(s, K=K, nx=48, method="grid")
    # another system object of equal content; list of ints for an array, 48.0 for 48
    assert key == design_key(generic(), K=[[-3, -2.5]], nx=48.0, method="grid")
    assert key == design_key(s, method="grid", nx=48, K=[[-3, -2.5]])  # order of arguments
    others = [design_key(s, K=K + [[1e-12, 0]], nx=48, method="grid"),
              design_key(s, K=K, nx=96, method="grid"),
              design_key(s, K=K, nx=48, method="power-series"),
              design_key(s, K=K, nx=48),
              design_key(s, K=[-3.0, -2.5], nx=48, method="grid"),  # the shape is content
              design_key(s, K=K, kernel_nx=48, method="grid"),  # the name is part of the key
              design_key(generic(f22=lambda x, y: 0.0 * x), K=K, nx=48, method="grid")]
    assert len({key, *others}) == len(others) + 1
    # poles as tuple, list or array, real or complex with zero imaginary part: one key
    p = design_key(s, L_x_poles=(-3.0, -4.0), L_d=None)
    assert p == design_key(s, L_x_poles=[-3, -4], L_d=None)
    assert p == design_key(s, L_x_poles=np.array([-3 + 0j, -4 + 0j]), L_d=None)
    assert p != design_key(s, L_x_poles=(-3.0, -4.0), L_d=False)
    assert design_key(s, p=[-1 + 2j, -1 - 2j]) != design_key(s, p=[-1 - 2j, -1 + 2j])


@pytest.mark.parametrize("value", [object(), {"a": 1}, len])
def test_design_key_refuses_what_it_cannot_encode(value):
    with pytest.raises(ParameterError) as info:
        design_key(generic(), method=value)
    assert info.value.parameter == "method"
    with pytest.raises(ParameterError, match="MixedSystem"):
        design_key("not a system", nx=48)
