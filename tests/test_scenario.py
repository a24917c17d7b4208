"""Presets, overrides and TOML configuration: round trips and clear errors."""

import numpy as np
import pytest

from thermobeam import ConfigError, ParameterError, load_config, load_preset
from thermobeam.model.blade import Blade


def test_paper_preset_contents():
    sc = load_preset("paper")
    assert sc.blade.params.E == 200e9 and sc.blade.scenario.Ad[0][1] == pytest.approx(np.pi)
    assert sc.design.c1bar == 10.0
    assert sc.system.n == 1 and sc.system.m == 2
    ini = sc.initial_values()
    x = np.linspace(0, 1, 7)
    # eta is given in beam variables; the general form stores eta_g = eta/r0.
    assert ini["eta0"](x) == pytest.approx(2 * np.sin(2 * np.pi * x) / sc.blade.r0)
    assert ini["d0"] == pytest.approx([7400, 7400])
    # Compatible heat profile: u(0) = q d(0) + p2 X(0) = 2 S0 - 2 Gamma = -150194.4, u(1) = 0
    # (docs/theory/blade_model.md §6; python scripts/blade_numbers.py, u0(0)).
    assert ini["u0"](np.array([0.0, 1.0])) == pytest.approx([14800 - 82497.2 * 2, 0], rel=1e-6)


def test_overrides_and_unknown_names():
    sc = load_preset("paper", scenario={"k1": 0.5}, simulation={"nx": 32})
    assert sc.blade.scenario.k1 == 0.5 and sc.simulation.nx == 32
    with pytest.raises(ConfigError, match=r"unknown preset 'papr'.*did you mean 'paper'"):
        load_preset("papr")
    with pytest.raises(ConfigError, match=r"unknown key 'nxx'.*did you mean 'nx'"):
        load_preset("paper", simulation={"nxx": 3})
    with pytest.raises(ConfigError, match=r"unknown section \[simulaton\]"):
        load_preset("paper", simulaton={"nx": 3})


def test_toml_config(tmp_path):
    good = tmp_path / "run.toml"
    good.write_text('preset = "paper"\nname = "softer"\n[scenario]\nk1 = 0.5\nq = [1.0, 2.0]\n'
                    '[initial]\nxi0 = "sin(pi*x)"\n[simulation]\nnx = 24\n')
    sc = load_config(good)
    assert sc.name == "softer" and sc.blade.scenario.q == (1.0, 2.0) and sc.simulation.nx == 24
    assert sc.initial_values()["xi0"](np.array([0.5])) == pytest.approx([1.0])
    typo = tmp_path / "typo.toml"
    typo.write_text('[scenario]\nkl = 0.5\n')
    with pytest.raises(ConfigError, match=r"unknown key 'kl' in \[scenario\].*did you mean .*'k1'"):
        load_config(typo)
    top = tmp_path / "top.toml"
    top.write_text('presett = "paper"\n')
    with pytest.raises(ConfigError, match="unknown top-level key 'presett'"):
        load_config(top)
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario\n')
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.toml")


@pytest.mark.parametrize("Q2", [1.2916847, -1.2916847])
def test_Q2_equal_to_plus_minus_sqrt_eps_is_rejected(Q2):
    s = Blade().s
    with pytest.raises(ParameterError) as info:
        Blade().with_(Q2=np.sign(Q2) * s)
    assert info.value.parameter == "[scenario] Q2" and "sqrt(eps)" in str(info.value)


@pytest.mark.parametrize("key, value, message", [
    ("kappa", 1e300, "must have magnitude <= 1e+08"),  # was an OverflowError in the kernels
    ("kappa", 1e-300, "must be >= 1e-08"),
    ("Q1", 1e300, "must have magnitude <= 1e+08"),  # was a pole placement at 6e284
    ("c", -1e300, "must have magnitude <= 1e+08"),  # ran silently
    ("omega_d", 1e300, "must have magnitude <= 1e+08"),  # ran silently
    ("Ad", [[0.0, 1e300], [-1e300, 0.0]], "must have magnitude <= 1e+08"),
])
def test_extreme_scenario_coefficients_are_refused_by_name(key, value, message):
    with pytest.raises(ParameterError) as info:
        load_preset("paper", scenario={key: value})
    assert info.value.parameter == f"[scenario] {key}" and message in str(info.value)


@pytest.mark.parametrize("key, value", [
    ("X0", [1e300]), ("xi0", "1e300*x"), ("z0", -1e200), ("eta_hat_offset", 1e101),
])
def test_extreme_initial_data_are_refused_by_name(key, value):
    # Before: accepted, and the run stopped at t = 0 with "simulation blew up: u(x=...)".
    with pytest.raises(ParameterError) as info:
        load_preset("paper", initial={key: value})
    assert info.value.parameter == f"[initial] {key}" and "<= 1e+100" in str(info.value)


def test_a_coefficient_at_the_range_limit_is_accepted():
    # The limit refuses nothing the model can use: kappa = 1e8 builds and designs a scenario.
    assert load_preset("paper", scenario={"kappa": 1e8}).blade.scenario.kappa == 1e8


def test_bad_blade_values_and_expressions():
    with pytest.raises(ParameterError, match=r"\[blade\] E"):
        Blade().with_(E=-1.0)
    with pytest.raises(ParameterError, match="omega0"):
        Blade().with_(omega0="timoshenko")
    with pytest.raises(ParameterError, match="is not a blade parameter"):
        Blade().with_(Young=1.0)
    # Refused when the scenario is built, before initial_values() or any other work.
    with pytest.raises(ParameterError, match=r"\[initial\] xi0"):
        load_preset("paper", initial={"xi0": "__import__('os')"})
    with pytest.raises(ParameterError, match=r"\[initial\] X0.*1 entries"):
        load_preset("paper", initial={"X0": [1.0, 2.0]})
    with pytest.raises(ParameterError, match="discretisation"):
        load_preset("paper", simulation={"discretisation": "fem"})


def test_empty_pole_lists_are_named():
    """Found by tests/test_config_fuzz.py: an empty list was a numpy error, not a named one."""
    for key in ("K_poles", "L_x_poles", "L_d_poles"):
        with pytest.raises(ParameterError, match=rf"\[design\] {key}.*must not be empty"):
            load_preset("paper", design={key: []})


def test_check_design_on_the_blade_and_its_keys():
    """The paper's blade meets every assumption of its design (Assumptions 1, 2, (gstx));
    a bad design value is named by its [design] key, a bad Ad by its [scenario] key."""
    sc = load_preset("paper")
    for loop in ("open", "state-feedback", "output-feedback"):
        sc.check_design(loop)
    with pytest.raises(ParameterError, match=r"'\[design\] K': A \+ B K must be Hurwitz"):
        load_preset("paper", design={"K": [[10.0]]}).check_design("state-feedback")
    bad = load_preset("paper", scenario={"Ad": [[0.5, 0.0], [0.0, 0.0]]})
    bad.check_design("state-feedback")  # Assumption 1 is the observer's
    with pytest.raises(ParameterError, match=r"'\[scenario\] Ad': Assumption 1"):
        bad.check_design("output-feedback")


def test_general_system_with_the_blade_defaults_says_where_sized_ones_are():
    from mms import generic_test_plant
    from thermobeam.runs.scenario import Scenario, general_scenario

    with pytest.raises(ParameterError, match=r"\[initial\] X0.*the blade's default.*"
                                             r"general_scenario\(system\)"):
        Scenario("mine", general=generic_test_plant())
    sc = general_scenario(generic_test_plant(), simulation={"nx": 24})
    assert sc.initial.X0 == (2.0, 2.0) and sc.design.K_poles == (-1.0, -2.0)
    with pytest.raises(ParameterError, match=r"\[design\] L_d_poles.*has 1") as info:
        general_scenario(generic_test_plant(), design={"L_d_poles": [-1.0]})
    assert "blade's default" not in str(info.value)  # the user's own value: no hint
