"""Property-based fuzzing of the TOML loader: any file gives a Scenario or a named error.

The property (the independent truth) is the loader's contract: whatever the bytes of a config
file, ``load_config`` returns a :class:`Scenario` or raises :class:`ConfigError` /
:class:`ParameterError` — never a ``TypeError``, ``KeyError``, numpy error or a traceback from
deep inside — and nothing from the file is executed.
"""

from __future__ import annotations

import math
from dataclasses import fields

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from thermobeam.errors import ConfigError, ParameterError
from thermobeam.runs.scenario import _SECTIONS, Scenario, load_config

VALID_KEYS = {name: [f.name for f in fields(cls)] for name, cls in _SECTIONS.items()}

EXPRESSION_TOKENS = ["x", "y", "sin", "(", ")", "+", "-", "*", "/", "**", "2", "0.5", "pi",
                     "__class__", ".", "[", "]", "lambda", ":", "'", "if", "else", "<", "log",
                     "9", "1j", ",", " "]


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _toml_float(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


scalars = st.one_of(
    st.integers(-10**6, 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(_toml_float),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=20).map(_toml_string),
    st.lists(st.sampled_from(EXPRESSION_TOKENS), max_size=12).map(
        lambda t: _toml_string("".join(t))),
    st.sampled_from(['"S0"', '"compatible"', '"euler-bernoulli"', '"upwind"', '"chebyshev"',
                     '"radau"', "1979-05-27", "07:32:00", '"paper"']),
)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4).map(
    lambda items: "[" + ", ".join(items) + "]"), max_leaves=8)


@st.composite
def documents(draw) -> str:
    lines = []
    if draw(st.booleans()):
        preset = draw(st.sampled_from(['"paper"', '"papr"', "3"]))
        lines.append(f"preset = {preset}")
    for section in draw(st.lists(st.sampled_from([*VALID_KEYS, "simulaton", "system"]),
                                 max_size=3, unique=True)):
        lines.append(f"[{section}]")
        keys = VALID_KEYS.get(section, []) + ["nx_points", "foo"]
        for key in draw(st.lists(st.sampled_from(keys), max_size=4, unique=True)):
            lines.append(f"{key} = {draw(values)}")
    return "\n".join(lines) + "\n"


def _load(path) -> None:
    try:
        result = load_config(path)
    except (ConfigError, ParameterError):
        return
    assert isinstance(result, Scenario)


FUZZ = {"deadline": None, "suppress_health_check": [HealthCheck.function_scoped_fixture]}


@settings(max_examples=300, **FUZZ)
@given(doc=documents())
@example(doc="[design]\nkernel_nx = 0\nK_poles = [0, []]\n")  # found by this test: ragged poles
@example(doc="[design]\nK_poles = []\n")  # found by this test: empty poles
def test_structured_documents_give_a_scenario_or_a_named_error(doc, tmp_path):
    path = tmp_path / "fuzz.toml"
    path.write_text(doc)
    _load(path)


@settings(max_examples=200, **FUZZ)
@given(data=st.binary(max_size=200))
def test_arbitrary_bytes_give_a_scenario_or_a_named_error(data, tmp_path):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(data)
    _load(path)
