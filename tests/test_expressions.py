"""The whitelist expression evaluator: numpy agreement, refusal of hostile input, limits,
pickling, and fuzzing (nothing but a finite array or a ParameterError ever comes out)."""

import copy
import dataclasses
import pickle
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thermobeam._core.expressions import (
    ALLOWED_CONSTANTS,
    ALLOWED_FUNCTIONS,
    MAX_LENGTH,
    Expression,
    compile_expression,
)
from thermobeam.errors import ParameterError

X = np.linspace(0.0, 1.0, 11)
KEY = "initial.xi0"

# Each expression next to the same formula written directly with numpy (the independent truth).
CASES = [
    ("2*sin(2*pi*x)", lambda x: 2 * np.sin(2 * np.pi * x)),
    ("exp(-(x - 0.5)**2 / 0.01)", lambda x: np.exp(-((x - 0.5) ** 2) / 0.01)),
    ("-x**2 + 2**-1*x", lambda x: -(x**2) + 0.5 * x),
    ("x if x < 0.5 else 1 - x", lambda x: np.where(x < 0.5, x, 1 - x)),
    ("where(x > 0.5, x**2, -x)", lambda x: np.where(x > 0.5, x**2, -x)),
    ("0.25 < x <= 0.75", lambda x: ((x > 0.25) & (x <= 0.75)).astype(float)),
    ("x < 0.2 or x > 0.8", lambda x: ((x < 0.2) | (x > 0.8)).astype(float)),
    ("x > 0.2 and not x > 0.8", lambda x: ((x > 0.2) & ~(x > 0.8)).astype(float)),
    ("(x < 0.5)*2 - (x < 0.25)", lambda x: 2.0 * (x < 0.5) - 1.0 * (x < 0.25)),
    ("7 // 2 + x % 0.3 - x // 0.25", lambda x: 3 + np.remainder(x, 0.3) - np.floor_divide(x, 0.25)),
    ("e**x + pi", lambda x: np.e**x + np.pi),
    ("sqrt(x)*cbrt(x) + abs(x - 0.5) + sign(x - 0.5)",
     lambda x: np.sqrt(x) * np.cbrt(x) + np.abs(x - 0.5) + np.sign(x - 0.5)),
    ("arctan2(x, 1 - x) + hypot(x, 2) + arcsin(x) + arccos(x) + arctan(x)",
     lambda x: np.arctan2(x, 1 - x) + np.hypot(x, 2) + np.arcsin(x) + np.arccos(x) + np.arctan(x)),
    ("minimum(x, 0.5) + maximum(x, 0.3) + clip(x, 0.2, 0.6) + heaviside(x - 0.5, 0.5)",
     lambda x: np.minimum(x, 0.5) + np.maximum(x, 0.3) + np.clip(x, 0.2, 0.6)
     + np.heaviside(x - 0.5, 0.5)),
    ("tanh(x) + sinh(x) - cosh(x) + tan(x) + floor(3*x) + ceil(3*x)",
     lambda x: np.tanh(x) + np.sinh(x) - np.cosh(x) + np.tan(x) + np.floor(3 * x)
     + np.ceil(3 * x)),
    ("log1p(x) + expm1(x) + log10(x + 1) + log2(x + 1)",
     lambda x: np.log1p(x) + np.expm1(x) + np.log10(x + 1) + np.log2(x + 1)),
    # The selected arm only is evaluated: log is never taken at x = 0.
    ("log(x) if x > 0 else -1", lambda x: np.where(x > 0, np.log(np.where(x > 0, x, 1)), -1)),
    ("3", lambda x: np.full_like(x, 3.0)),
]


@pytest.mark.parametrize("text, numpy_formula", CASES, ids=[c[0] for c in CASES])
def test_agrees_with_numpy(text, numpy_formula):
    """Truth: the same formula evaluated directly with numpy."""
    result = compile_expression(text, KEY)(X)
    assert result.dtype == np.float64 and result.shape == X.shape
    np.testing.assert_allclose(result, numpy_formula(X), rtol=1e-14, atol=1e-15)


def test_two_variables_broadcast():
    """Truth: numpy broadcasting of the same formulas over an (n, 1) x (m,) grid."""
    x, y = X[:, None], np.linspace(0.0, 2.0, 7)
    kernel = compile_expression("exp(-(x - y))", "kernel", ("x", "y"))
    np.testing.assert_allclose(kernel(x, y), np.exp(-(x - y)), rtol=1e-14)
    assert kernel(x, y).shape == (11, 7)
    branch = compile_expression("x*y if x > y else y", "kernel", ("x", "y"))
    np.testing.assert_allclose(branch(x, y), np.where(x > y, x * y, y), rtol=1e-14)


def test_shapes_of_scalars_and_lists():
    """Truth: numpy's broadcast shape of the inputs; constants fill it."""
    assert compile_expression("x + 1", KEY)(0.5).shape == ()
    assert compile_expression("x + 1", KEY)(0.5) == 1.5
    assert compile_expression("1 if x < 0.5 else 2", KEY)(0.7) == 2.0
    np.testing.assert_array_equal(compile_expression("x", KEY)([0.1, 0.2]), [0.1, 0.2])
    assert compile_expression("2", KEY)(np.zeros((2, 3))).tolist() == [[2.0] * 3] * 2
    with pytest.raises(TypeError, match="takes 1 argument"):
        compile_expression("x", KEY)(X, X)


def test_result_is_a_fresh_array():
    """Truth: writing into a result must not change the input (a constant's broadcast view,
    or ``x`` itself, would alias)."""
    x = X.copy()
    compile_expression("x", KEY)(x)[:] = 7.0
    np.testing.assert_array_equal(x, X)


def hostile_forms(marker: str) -> list[str]:
    """Refused constructs; those marked run ``touch marker`` (or open it) if ever executed."""
    run = f"__import__('os').system('touch {marker}')"
    return [
        run,
        f"x if x < 0 else {run}",
        "().__class__.__bases__[0].__subclasses__()",
        "x.__class__.__mro__[-1].__subclasses__()",
        f"(lambda: {run})()",
        "lambda: 0",
        f"[{run} for _ in (1,)]",
        f"{{{run} for _ in (1,)}}",
        "{k: 1 for k in ()}",
        f"sum({run} for _ in (1,))",
        "(y := 2)",
        "f'{x}'",
        "f'{" + run.replace("'", '"') + "}'",
        "x.real",
        "sin.__call__(x)",
        "x[0]",
        "x[0:2]",
        "sin(*[x])",
        "sin(x=x)",
        "sin(**{'x': x})",
        "sin(x)(x)",
        f"open('{marker}', 'w')",
        "eval('1')",
        "exec('import os')",
        "getattr(x, '__class__')",
        "globals()",
        "__builtins__",
        "__class__",
        "{1: 2}",
        "{1, 2}",
        "[x]",
        "(x, x)",
        "1j*x",
        "'a'",
        "b'a'",
        "True + x",
        "None",
        "...",
        "1e999 * x",
        "x @ x",
        "x << 1",
        "x | 1",
        "~x",
        "x is x",
        "x in x",
        "await x",
        "(yield x)",
        "foo(x)",
        "sin",
        "y + x",
        "x if x else",
        "x +",
        "",
        "import os",
        f"x; {run}",
        "x\0",
        "(" * 250 + "x" + ")" * 250,
    ]


def test_hostile_forms_are_refused_without_side_effects(tmp_path):
    """Truth: a ParameterError for every form, and the marker file a leak would create is
    absent afterwards."""
    marker = tmp_path / "pwned"
    forms = hostile_forms(str(marker))
    assert len(forms) >= 25
    for text in forms:
        with pytest.raises(ParameterError) as info:
            compile_expression(text, KEY)
        assert info.value.parameter == KEY, text
    assert not marker.exists()


@pytest.mark.parametrize("text, construct", [
    ("x.real", "attribute access"), ("x[0]", "subscript"),
    ("(lambda: 1)()", "named functions may be called, not a lambda"),
    ("lambda: 1", "lambda"), ("[x for x in ()]", "list comprehension"), ("(y := 2)", ":="),
    ("f'{x}'", "f-string"), ("sin(*[x])", "starred"), ("sin(x=x)", "keyword"),
    ("{1: 2}", "dict"), ("1j*x", "complex"), ("'a'", "string"), ("True + x", "boolean"),
    ("None", "None"), ("...", r"\.\.\."), ("__builtins__", "unknown name '__builtins__'"),
    ("x if x else", "invalid syntax"), ("x ** 2 @ x", "'@'"),
    ("x.real(x)", "not attribute access"),
])
def test_messages_name_the_construct(text, construct):
    """Truth: the construct's name as written in the test."""
    with pytest.raises(ParameterError, match=construct):
        compile_expression(text, KEY)


@pytest.mark.parametrize("text, message", [
    ("sin(x, x)", "'sin' takes 1 argument"),
    ("arctan2(x)", "'arctan2' takes 2 argument"),
    ("where(x, x)", "'where' takes 3 argument"),
    ("foo(x)", "unknown function 'foo'"),
    ("x(1)", "unknown function 'x'"),
    ("sin + x", "'sin' must be called"),
])
def test_arity_and_unknown_functions_name_the_function(text, message):
    """Truth: the function's name and arity as written in the test."""
    with pytest.raises(ParameterError, match=message):
        compile_expression(text, KEY)


@pytest.mark.parametrize("value", [1.5, None, b"x", ["x"], np.float64(2.0)])
def test_non_strings_are_refused(value):
    with pytest.raises(ParameterError, match="must be an expression string"):
        compile_expression(value, KEY)


def test_invalid_variable_names_are_a_programming_error():
    for variables in [("sin",), ("pi",), ("__x",), ("x", "x"), ("1x",)]:
        with pytest.raises(ValueError, match="variable"):
            compile_expression("1", KEY, variables)


@pytest.mark.parametrize("text", [
    "(" * 10000 + "x" + ")" * 10000,  # over the length cap: the parser never sees it
    "x+" * 50000 + "x",  # 100 kB
    "-" * 900 + "x",  # parses, but deeper than the depth cap
    "sin(" * 100 + "x" + ")" * 100,
    "x<" * 300 + "x",  # flat, but more nodes than the cap
    "1" * 400,  # an integer literal beyond float64
])
def test_size_limits(text):
    """Truth: each text exceeds a documented limit (length, depth, nodes, float64 range)."""
    with pytest.raises(ParameterError):
        compile_expression(text, KEY)


def test_depth_and_nesting_within_the_length_cap():
    text = "x" + " + 0" * ((MAX_LENGTH - 1) // 4)
    assert len(text) <= MAX_LENGTH
    with pytest.raises(ParameterError, match="nested deeper"):  # accepted length, too deep
        compile_expression(text, KEY)
    assert compile_expression("(" * 150 + "x" + ")" * 150, KEY)(0.25) == 0.25


@pytest.mark.parametrize("text, x, reason", [
    ("9**9**9 + x", X, "overflows"),  # float64 overflow, never a Python big-int computation
    ("exp(x)", np.array([1000.0]), "overflows"),
    ("1/x", np.array([0.0, 1.0]), "divides by zero"),
    ("x // 0 + 1", X, "divides by zero"),
    ("log(x - 2)", X, "undefined"),
    ("log(x)", np.array([0.0]), "divides by zero"),
    ("sqrt(x)", np.array([-1.0]), "undefined"),
    ("x % 0", X, "undefined"),
    ("x", np.array([np.inf]), "not finite"),
])
def test_evaluation_errors_name_the_key(text, x, reason):
    """Truth: IEEE 754 says each of these overflows, divides by zero or is invalid at x."""
    expression = compile_expression(text, KEY)
    with pytest.raises(ParameterError, match=reason) as info:
        expression(x)
    assert info.value.parameter == KEY and KEY in str(info.value)


def test_underflow_is_zero():
    """Truth: exp(-1000) underflows to 0.0 in IEEE 754, which is the right answer."""
    assert compile_expression("exp(-x)", KEY)(1000.0) == 0.0


def test_pickle_equality_and_hash():
    """Truth: a pickled and restored expression evaluates identically; equality and hash go by
    (source, variables) only."""
    expression = compile_expression("x*exp(-y)", "kernel", ("x", "y"))
    for clone in (pickle.loads(pickle.dumps(expression)), copy.deepcopy(expression)):
        assert clone == expression and hash(clone) == hash(expression)
        assert clone.key == "kernel" and clone.variables == ("x", "y")
        np.testing.assert_array_equal(clone(X, 2 * X), expression(X, 2 * X))
    assert compile_expression("x*exp(-y)", "other", ("x", "y")) == expression
    assert compile_expression("x*exp(-y)", "kernel", ("y", "x")) != expression
    assert compile_expression("x*exp(-x)", KEY) != compile_expression("x*exp(-x) ", KEY)
    assert {expression: 1}[compile_expression("x*exp(-y)", "k", ("x", "y"))] == 1
    assert "exp" in repr(expression) and "_evaluate" not in repr(expression)


def test_replace_recompiles():
    """Truth: the replaced source's value, not the original's."""
    expression = dataclasses.replace(compile_expression("x", KEY), source="x**2")
    assert expression(3.0) == 9.0
    assert Expression("x + 1", KEY)(1.0) == 2.0


def test_public_tables():
    assert ALLOWED_CONSTANTS["pi"] == np.pi and ALLOWED_CONSTANTS["e"] == np.e
    assert ALLOWED_FUNCTIONS["abs"].implementation is np.abs
    assert ALLOWED_FUNCTIONS["where"].arity == 3 and ALLOWED_FUNCTIONS["hypot"].arity == 2


FUZZ_X = np.linspace(0.0, 1.0, 5)


def _finite_array_or_parameter_error(text: str) -> None:
    try:
        result = compile_expression(text, KEY)(FUZZ_X)
    except ParameterError:
        return
    assert isinstance(result, np.ndarray) and result.dtype == np.float64
    assert result.shape == FUZZ_X.shape and np.all(np.isfinite(result))


@settings(max_examples=300, deadline=None)
@given(st.text())
def test_fuzz_arbitrary_text(text):
    """Truth: the contract itself (a finite float array of x's shape, or ParameterError)."""
    _finite_array_or_parameter_error(text)


TOKENS = ["x", "y", "pi", "e", "sin", "exp", "log", "sqrt", "where", "clip", "arctan2", "0",
          "1", "2.5", "1e308", "9", "+", "-", "*", "/", "//", "%", "**", "<", "<=", "==", "!=",
          "(", ")", ",", ".", "[", "]", "{", "}", ":", "'", '"', "f'", "lambda", "__class__",
          "__import__", "if", "else", "and", "or", "not", "for", "in", "is", ":=", "*", "=",
          "j", "True", "None", "...", " "]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=25).map("".join))
def test_fuzz_token_soup(text):
    """Truth: the contract itself, on strings of expression-like tokens."""
    _finite_array_or_parameter_error(text)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=25).map(" ".join))
def test_fuzz_spaced_tokens(text):
    """Truth: the contract itself; spaces between tokens make valid expressions more likely."""
    _finite_array_or_parameter_error(text)


@pytest.mark.parametrize("filter_", ["default", "error"])
def test_a_number_followed_at_once_by_a_name_is_refused_under_any_warning_filter(filter_):
    # Python's parser only warns about these (a SyntaxError where warnings are errors); they
    # are refused before it runs, the same way under any filter.
    with warnings.catch_warnings():
        warnings.simplefilter(filter_)
        for text in ("1if x else 2", "0x1for", "x + 1e5if x else 2", "y2.50and 1", "1or x",
                     "f'{1if x else 2}'"):
            with pytest.raises(ParameterError, match="a number followed at once by a name"):
                compile_expression(text, "k", ("x", "y"))
        for text, value in (("1e5*x", 1e5), ("1.e-3 + x", 1.001), ("0x1f*x", 31.0),
                            ("1_000*x", 1000.0), (".5*x", 0.5), ("2*x  # 1st mode", 2.0),
                            ("1 if x else 2", 1.0)):
            assert compile_expression(text, "k")(1.0) == value, text


def test_compiling_leaves_the_warning_filters_alone(monkeypatch):
    # The filters are process-wide: a thread of a Dask worker that compiles an expression
    # while a case records its warnings on another would interleave with it.  Truth: the
    # warnings machinery made to fail if used.
    def used(*args, **kwargs):
        raise AssertionError("the warnings module's state was touched")

    for name in ("catch_warnings", "simplefilter", "filterwarnings", "resetwarnings"):
        monkeypatch.setattr(warnings, name, used)
    assert compile_expression("0.25*exp(-(x - y))", "f22", ("x", "y"))(1.0, 1.0) == 0.25
    with pytest.raises(ParameterError, match="backslash"):
        compile_expression("'\\d'", "k")
    with pytest.raises(ParameterError, match="a string literal is not allowed"):
        compile_expression("'a'", "k")
