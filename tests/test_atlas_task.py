"""The atlas's shared margins (thermobeam.robustness.atlas_task): a loop that ``shares_with``
another is the same system as it wherever SHARED_MARGINS are searched, checked on the
assembled matrices of the paper's blade (the slender, the mismatched and the full plant), and
a different system where it is not the same loop (an input delay, sampled measurements), so
that the comparison can tell them apart."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from thermobeam.errors import ParameterError
from thermobeam.plant.timoshenko import TimoshenkoModel
from thermobeam.robustness.atlas_task import (
    DESIGNS,
    SHARED_MARGINS,
    AtlasTaskSettings,
    GridResult,
    atlas_loop,
    grid_task,
    shared_loops,
    with_shared,
)
from thermobeam.robustness.full_plant import full_plant_loop, model_at
from thermobeam.robustness.loop_margins import LoopMargins
from thermobeam.robustness.loops import Implementation, _delay_inputs
from thermobeam.robustness.margins import Margin, MarginStatus
from thermobeam.robustness.mismatch import mismatched_loop
from thermobeam.runs.scenario import load_preset

AP = "output-feedback-applied-predictor"


@pytest.fixture(scope="module")
def loops():
    sc = load_preset("paper")
    cache: dict = {}
    (ap, plant), (of, _) = (atlas_loop(sc, name, 24, cache)
                            for name in (AP, DESIGNS[AP].shares_with))
    return sc, plant, ap, of


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _matrices(s):
    return s.M, s.G, s.W


def test_only_the_observers_input_and_measurement_hold_differ():
    for name, v in DESIGNS.items():
        if v.shares_with is not None:
            other = DESIGNS[v.shares_with]
            differ = {f.name for f in dataclasses.fields(v)
                      if getattr(v, f.name) != getattr(other, f.name)}
            assert differ <= {"observer_input", "measurement_hold", "shares_with"}, name


def test_where_the_shared_margins_are_searched_the_two_loops_are_one_system(loops):
    sc, plant, ap, of = loops
    assert ap.observer_input != of.observer_input
    assert ap.measurement_hold != of.measurement_hold
    h, tau = 1e-3, 1e-4
    for impl in (Implementation(), Implementation(control_period=h),  # nominal, control-only h*
                 Implementation(measurement_delay=tau)):
        assert _same(_matrices(ap.system(impl)), _matrices(of.system(impl))), impl
    # the measurement delay margin's loop transfer: the delayed measurements as inputs
    assert _same(_delay_inputs(ap, ap.system(), False, True),
                 _delay_inputs(of, of.system(), False, True))
    # the mismatch margins and the Monte Carlo: the plant in error
    for deltas in ({"E": 0.01}, {"kappa": -0.02, "c": 0.01}):
        a, o = (mismatched_loop(lp, sc, plant.grid, deltas) for lp in (ap, of))
        assert _same(_matrices(a.system()), _matrices(o.system())), deltas
    # the slenderness margins: the full plant, with and without the matched damper
    model = TimoshenkoModel.from_blade(sc.blade)
    for damped in (False, True):
        a, o = (full_plant_loop(lp, plant, model_at(model, 1e-3, matched_damper=damped))
                for lp in (ap, of))
        assert _same(_matrices(a.system()), _matrices(o.system())), damped


def test_where_they_are_not_shared_the_two_loops_differ(loops):
    _, _, ap, of = loops
    for impl in (Implementation(input_delay=1e-4), Implementation(measurement_period=1e-3),
                 Implementation(control_period=1e-3, measurement_period=1e-3)):
        assert not _same(_matrices(ap.system(impl)), _matrices(of.system(impl))), impl
    assert not _same(_delay_inputs(ap, ap.system(), True, False),
                     _delay_inputs(of, of.system(), True, False))


def _margin(parameter: str, value: float) -> Margin:
    return Margin(parameter, value, MarginStatus.FOUND, value, value * 1.01)


def _result(name: str, rate: float, seed: float, shared_from: str | None = None
            ) -> GridResult:
    names = ("max_control_period", "max_measurement_period", "max_control_only_period",
             "input_delay_margin", "measurement_delay_margin", "slenderness_margin",
             "slenderness_margin_damped")
    margins = LoopMargins(rate, **{n: _margin(n, seed + i) for i, n in enumerate(names)})
    checks = {n: {"passed": True, "seed": seed} for n in names}
    return GridResult(name, 24, True, rate, margins, cross_checks=checks,
                      monte_carlo={"seed": seed}, shared_from=shared_from)


def test_with_shared_takes_exactly_the_shared_parts_from_the_base_task():
    own = _result(AP, -1.0, 10.0, "output-feedback")
    base = _result("output-feedback", -1.0, 20.0)
    merged = with_shared(own, base)
    assert merged.shared_from == "output-feedback" and merged.monte_carlo == {"seed": 20.0}
    for name, m in merged.margins.single():
        source = base if name in SHARED_MARGINS else own
        assert m == source.margins.get(name), name
        assert merged.cross_checks[name] == source.cross_checks[name], name
    assert list(merged.cross_checks) == [n for n, _ in merged.margins.single()]
    assert merged.seconds == own.seconds and merged.log == own.log
    assert GridResult.from_json(merged.to_json()) == merged


def test_with_shared_refuses_a_task_that_is_not_the_one_left_to():
    own, base = _result(AP, -1.0, 10.0, "output-feedback"), _result("output-feedback", -1.0, 20)
    for result, other in ((own, _result("state-feedback", -1.0, 20.0)),
                          (own, dataclasses.replace(base, nx=32)),
                          (own, dataclasses.replace(base, checks=False)),
                          (_result(AP, -1.0, 10.0), base)):  # computed everything itself
        with pytest.raises(ValueError, match="is not the task"):
            with_shared(result, other)


def test_the_loops_that_share_are_those_whose_other_loop_is_in_the_atlas():
    assert shared_loops(tuple(DESIGNS)) == (AP,)
    assert shared_loops((AP, "state-feedback")) == ()
    assert shared_loops(("output-feedback", "lqg")) == ()


def test_a_loop_that_shares_nothing_cannot_be_run_shared():
    with pytest.raises(ParameterError, match=r"atlas\.shared"):
        grid_task(load_preset("paper"), "output-feedback", 24, False,
                  AtlasTaskSettings(shared=True))
