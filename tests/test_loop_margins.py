"""Every margin of a loop by one function (thermobeam.robustness.loop_margins) and the one
margin record (thermobeam.robustness.margins.Margin).

Independent truths: the scalar loop x' = a x + b U(t - tau), U = -k x (a = 1, b = 1, k = 2)
has tau* = arccos(a / (b k)) / sqrt((b k)^2 - a^2) and, held, h* = ln((bk/a + 1)/(bk/a - 1)) / a
= ln 3 > 1, beyond the period search's end (1); with k = 1/2 it is unstable (a - b k > 0).
The record's JSON and store forms are compared with the forms written out here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from thermobeam.robustness.loop_margins import MarginSettings, compute_margins
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.margins import SEARCH_TO, Margin, MarginMethod, MarginStatus

TAU_STAR = math.acos(1 / 2) / math.sqrt(3)


def scalar_loop(k: float = 2.0, L: float | None = None) -> LinearLoop:
    one = np.array([[1.0]])
    kw = {} if L is None else {"L": np.array([[L]]), "A_o": np.array([[1.0 - L]])}
    return LinearLoop("scalar", one, one, one, np.array([[-k]]), np.array([0]), **kw)


def test_the_scalar_loops_margins_are_the_closed_forms():
    m = compute_margins(scalar_loop())
    assert m.nominal_rightmost_eigenvalue == pytest.approx(-1.0, rel=1e-12)
    h = m.max_control_period
    # h* = ln 3 lies beyond the search: known only as more than its end
    assert h.status == MarginStatus.STABLE_THROUGHOUT and h.lower == SEARCH_TO
    assert h.value is None and h.to_json() == {"above": SEARCH_TO}
    tau = m.input_delay_margin
    assert tau.method == MarginMethod.NYQUIST and tau.found
    assert tau.value == pytest.approx(TAU_STAR, rel=1e-9)
    spectrum = m.input_delay_margin_spectrum
    assert spectrum.method == MarginMethod.RATE_SCAN
    assert spectrum.lower <= TAU_STAR * (1 + 1e-9) and spectrum.upper >= TAU_STAR * (1 - 1e-9)
    # state feedback has no measurement channel; nothing asked for is absent
    assert m.max_measurement_period is None and m.measurement_delay_margin is None
    assert m.slenderness_margin is None and m.mismatch_margins == ()
    assert [name for name, _ in m.single()] == [
        "max_control_period", "input_delay_margin", "input_delay_margin_spectrum"]


def test_settings_leave_out_the_second_methods():
    m = compute_margins(scalar_loop(L=3.0), MarginSettings(control_only=False))
    assert m.max_control_only_period is None and m.input_delay_margin_spectrum is None
    assert [name for name, _ in m.single()] == [
        "max_control_period", "max_measurement_period", "input_delay_margin",
        "measurement_delay_margin"]
    with_control_only = compute_margins(scalar_loop(L=3.0))
    assert with_control_only.max_control_only_period is not None


def test_an_unstable_loop_has_every_margin_unstable_nominal():
    m = compute_margins(scalar_loop(k=0.5, L=3.0))
    assert m.nominal_rightmost_eigenvalue == pytest.approx(0.5, rel=1e-12)
    for name, margin in m.single():
        assert margin.status == MarginStatus.UNSTABLE_NOMINAL, name
        assert margin.to_json() == {"unstable": True}
    # each margin bounds the same parameter whether or not the loop is stable
    stable = compute_margins(scalar_loop(L=3.0))
    assert [(n, x.parameter) for n, x in m.single()] == [
        (n, x.parameter) for n, x in stable.single()]


@pytest.mark.parametrize("margin, json, stored", [
    (Margin("p", 0.25, MarginStatus.FOUND, 0.24, 0.26), 0.25,
     {"": 0.25, "_status": "found", "_lower": 0.24, "_upper": 0.26}),
    (Margin("p", None, MarginStatus.STABLE_THROUGHOUT, 1.0, None), {"above": 1.0},
     {"": np.nan, "_status": "stable-throughout", "_lower": 1.0, "_upper": np.nan}),
    (Margin("p", None, MarginStatus.UNSTABLE_AT_START, None, 1e-8), {"below": 1e-8},
     {"": np.nan, "_status": "unstable-at-start", "_lower": np.nan, "_upper": 1e-8}),
    (Margin("p", None, MarginStatus.NO_CROSSING, None, None, MarginMethod.NYQUIST),
     {"above": "no crossing found"},
     {"": np.nan, "_status": "no-crossing", "_lower": np.nan, "_upper": np.nan}),
    (Margin("p", None, MarginStatus.UNRESOLVED, None, 3.6e-7, MarginMethod.NYQUIST,
            frequency=6.1, crossings=((6.1, 3.6e-7),), resolution=9e5),
     {"unresolved": 3.6e-7},
     {"": np.nan, "_status": "unresolved", "_lower": np.nan, "_upper": 3.6e-7}),
    (None, None,
     {"": np.nan, "_status": "not computed", "_lower": np.nan, "_upper": np.nan}),
])
def test_the_margin_record_in_json_and_store(margin, json, stored):
    if margin is not None:
        assert margin.to_json() == json
        assert margin.found is (margin.status == "found")
        # its field-by-field form reads back as the same record (the atlas's stored results)
        assert Margin.from_dict(margin.to_dict()) == margin
    got = Margin.stored(margin)
    assert list(got) == [suffix for suffix, _, _ in Margin.STORED]
    for suffix, want in stored.items():
        if isinstance(want, str):
            assert got[suffix] == want
        else:
            assert (np.isnan(got[suffix]) if np.isnan(want) else got[suffix] == want)
