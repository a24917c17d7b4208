"""The loops by name (thermobeam._core.loop): a Loop and its string are the same loop."""

from __future__ import annotations

import numpy as np


def test_a_loop_is_its_name_everywhere():
    # Truth: the paper's three loops by the names the config files and the command line use;
    # a run asked for by the enum is the run asked for by the name, bit for bit.
    from thermobeam import Loop, load_preset, simulate_scenario
    from thermobeam._core.loop import CLOSED_LOOPS, LOOPS

    assert LOOPS == ("open", "state-feedback", "output-feedback")
    assert LOOPS[1:] == CLOSED_LOOPS and all(Loop(name) == name for name in LOOPS)
    scenario = load_preset("paper", simulation={"nx": 16, "t_final": 0.2, "dt_out": 0.1})
    by_enum = simulate_scenario(scenario, loop=Loop.OPEN)
    by_name = simulate_scenario(scenario, loop="open")
    assert type(by_enum.summary.loop) is str and by_enum.summary.loop == "open"
    assert np.array_equal(by_enum.dataset["X"].values, by_name.dataset["X"].values)
