"""Your own system from a TOML ``[system]`` section, no Python needed (thermobeam.runs.scenario).

Independent truths: the generic test plant of tests/mms.py, built in Python from its own
callables (same MixedSystem.fingerprint, same open-loop spectrum as computed from that
plant); the documented design defaults of a general system (eig(A + B K) = -1, -2,
eig(A - L_x C) = -5, -6, eig(A_d - L_d q) = -2, -3, checked from the gains the run reports);
exponential decay of the closed loops (rightmost eigenvalue < 0, X(T) << X(0)); the loader's
contract (any [system] table gives a Scenario or one named error).
"""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mms import generic_test_plant
from thermobeam.cli import main
from thermobeam.errors import ConfigError, ParameterError
from thermobeam.model.system import MixedSystem
from thermobeam.numerics.grid import make_grid
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.runs.scenario import (
    SYSTEM_KEYS,
    DesignParameters,
    InitialData,
    Scenario,
    general_design,
    general_initial,
    general_scenario,
    load_config,
)

# The generic plant of tests/mms.py (generic_test_plant_coefficients), written out by hand.
REQUIRED = """\
[system]
eps1 = 0.8
eps2 = 1.25
kappa0 = 0.4
q0 = 1.1
q1 = 0.9
A = [[0, 1], [1, -0.5]]
B = [[0], [1]]
C = [[1, 0.5]]
p2 = [[0.7, -0.3]]
q = [[1, 0.5]]
Ad = [[0, "pi"], ["-pi", 0]]
"""
GENERIC = REQUIRED + """\
c0 = 0.6
cz = 0.4
c1 = "0.8 + 0.4*x"
c2 = "-0.6 + 0.5*sin(2*x)"
g1 = "0.3*cos(x)"
g2 = "-0.2 + 0.3*x"
mu1 = "0.5 + 0.2*x"
mu2 = "0.7 - 0.3*x**2"
D1 = ["0.2*x", -0.1]
D2 = [0.3, "0.2*cos(x)"]
G1 = [0.1, "0.2*x"]
G2 = ["0.25 - 0.1*x", 0.15]
f11 = "0.3*sin(x + y)"
f12 = "0.4*(x - y) + 0.1"
f13 = "0.2*cos(x*y)"
f21 = "-0.3 + 0.2*x*y"
f22 = "0.25*exp(-(x - y))"
f23 = "0.3*sin(x - 2*y)"
"""
SMALL = """
[design]
kernel_nx = 48
observer_nx = 16
[simulation]
nx = 24
t_final = 10.0
dt_out = 0.05
"""


def write(tmp_path, text: str, name: str = "mine.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_config_reproduces_the_generic_plant(tmp_path):
    """Truth: the Python-built generic plant (tests/mms.py, its own callables)."""
    sc = load_config(write(tmp_path, GENERIC))
    assert sc.blade is None and sc.name == "mine" and sc.general.meta["source"] == "[system]"
    reference = generic_test_plant().fingerprint()
    assert sc.system.fingerprint() == reference
    # Worker processes receive the scenario pickled: Expressions travel as their text.
    assert pickle.loads(pickle.dumps(sc)).system.fingerprint() == reference
    # Provenance: the expressions are in the summary that results.nc stores (system_json).
    functions = json.loads(json.dumps(sc.system.summary()))["functions"]
    assert functions["f22"] == "0.25*exp(-(x - y))" and functions["D1"] == ["0.2*x", -0.1]
    assert functions["c1"] == "0.8 + 0.4*x"
    # The Python equivalent: the same system with the same defaults.
    py = general_scenario(generic_test_plant(), name="mine")
    assert py.initial == sc.initial and py.design == sc.design


def test_row_and_constant_forms(tmp_path):
    """D_i, G_i as a 1 x n matrix or (k = 1) a single entry; constants as expressions."""
    text = REQUIRED + 'D1 = [["0.2*x", -0.1]]\nc0 = "pi/2"\nG1 = [0.1, 0.2]\n'
    sy = load_config(write(tmp_path, text)).system
    x = np.linspace(0, 1, 5)
    assert sy.c0 == pytest.approx(np.pi / 2) and sy.Ad[0, 1] == np.pi
    assert sy.D1(x) == pytest.approx(np.stack([0.2 * x, np.full(5, -0.1)], axis=-1))
    assert sy.G1.constant == pytest.approx([0.1, 0.2])  # numbers only: a constant row
    one = REQUIRED.replace("A = [[0, 1], [1, -0.5]]", "A = -1").replace(
        "B = [[0], [1]]", "B = 1").replace("C = [[1, 0.5]]", "C = 1").replace(
        "p2 = [[0.7, -0.3]]", "p2 = 0") + 'D2 = "x"\n'
    sy = load_config(write(tmp_path, one, "one.toml")).system
    assert sy.n == 1 and sy.D2(x)[:, 0] == pytest.approx(x)


def _spectrum(text: str) -> dict[int, np.ndarray]:
    out = {}
    for line in text.splitlines():
        if line.startswith("nx ="):
            head, values = line.split(":")
            out[int(head.split("=")[1])] = np.array(
                [complex(v[:-1] + "j") for v in values.split() if v.endswith("i")])
    return out


def _ordered(v: np.ndarray) -> np.ndarray:
    """Eigenvalues by decreasing real part, conjugates by increasing imaginary part."""
    return v[np.lexsort((v.imag.round(5), -v.real.round(5)))]


def test_open_loop_spectrum_from_the_cli_equals_the_python_plant(tmp_path, capsys):
    """Truth: eig of the semi-discrete operator of the Python-built plant (d rows left out)."""
    path = write(tmp_path, GENERIC)
    assert main(["spectrum", "--config", str(path), "--nx", "16", "24", "--count", "4"]) == 0
    printed = _spectrum(capsys.readouterr().out)
    assert sorted(printed) == [16, 24]
    for nx, lam in printed.items():
        plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", nx))
        keep = np.r_[0: plant.layout.d.start]
        ref = np.linalg.eigvals(plant.A[np.ix_(keep, keep)])
        ref = ref[np.argsort(-ref.real)][:4]
        assert _ordered(lam) == pytest.approx(_ordered(ref), abs=2e-6)  # 6 decimals printed
    assert printed[16][0].real > 0  # the open loop is unstable: feedback is needed


@pytest.mark.parametrize("loop", ["state-feedback", "output-feedback"])
def test_closed_loops_from_the_cli_decay(tmp_path, capsys, loop):
    """Truths: the documented defaults of a general system (n = m = 2) placed exactly; the
    loop decays (rightmost eigenvalue = max K_poles = -1, X(T) << X(0))."""
    path = write(tmp_path, GENERIC + SMALL)
    out = tmp_path / loop
    assert main(["simulate", "--config", str(path), "--loop", loop, "--out", str(out),
                 "--no-figures", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    design, metrics = s["design"], s["metrics"]
    sy = generic_test_plant()
    K = np.array(design["controller"]["K"])
    assert np.sort(np.linalg.eigvals(sy.A + sy.B @ K).real) == pytest.approx([-2, -1], abs=1e-9)
    assert design["spectrum"]["rightmost_eigenvalue"] == pytest.approx(-1.0, abs=1e-4)
    assert metrics["X_final"] < 1e-2 * metrics["X_initial"]  # norms |X(T)|, |X(0)|
    if loop == "output-feedback":
        Lx = np.array(design["observer"]["L_x"])[:, None]
        Ld = np.array(design["observer"]["L_d"])[:, None]
        assert np.sort(np.linalg.eigvals(sy.A - Lx @ sy.C).real) == pytest.approx([-6, -5])
        assert np.sort(np.linalg.eigvals(sy.Ad - Ld @ sy.q).real) == pytest.approx([-3, -2])
    with xr.open_dataset(out / "results.nc") as ds:
        assert ds["X"].values[0] == pytest.approx([2.0, 2.0])  # general_initial(2, 2)
        assert np.abs(ds["X"].values[-1]).max() < 1e-2
        assert json.loads(ds.attrs["system_json"])["functions"]["f23"] == "0.3*sin(x - 2*y)"


BAD = [
    ("f222 = 1", "unknown key 'f222' in [system] (did you mean 'f22'"),
    ("A = [[0, 1]]", "parameter '[system] A': must be a square"),
    ('c1 = "1j*x"', "parameter '[system] c1': is not an allowed expression in x: a complex"),
    ('c2 = "__import__(\'os\').system(\'ls\')"', "parameter '[system] c2': is not an allowed"),
    ("D1 = [0.1]", "parameter '[system] D1': must have n = 2 entries"),
    ("G2 = [[0.1, 0.2], [0.3, 0.4]]", "parameter '[system] G2': must be one row"),
    ('f22 = "exp(z - y)"', "'[system] f22': is not an allowed expression in x, y: unknown name"),
    ('mu1 = "x*y"', "'[system] mu1': is not an allowed expression in x: unknown name 'y'"),
    ('mu2 = "log(x)"', "parameter '[system] mu2': divides by zero"),
    ("g1 = true", "parameter '[system] g1': must be a number or an expression in x"),
    ("[blade]\nE = 1e9", "[blade] describes the blade and cannot be combined with [system]"),
    ("[choices]\nomega0 = 'euler-bernoulli'", "[choices] describes the blade"),
    ("[initial]\nX0 = [1.0]", "parameter '[initial] X0': must have 2 entries"),
    # Extreme but finite: refused by the coefficient range (COEFFICIENT_MAX), not by the
    # overflow they caused before (kappa0: OverflowError in the heat kernels; eps1 = 1e300: a
    # negative array size; eps1 = 1e-300 ran into a degenerate grid)
    ("c0 = 1e300", "parameter '[system] c0': must have magnitude <= 1e+08"),
    ('f13 = "1e300*x"', "parameter '[system] f13': must have magnitude <= 1e+08 on [0, 1]"),
    ("[design]\nL_d_poles = [-2.0]", "parameter '[design] L_d_poles': must have 2 entries"),
]


@pytest.mark.parametrize("extra, message", BAD, ids=[b[0].split("=")[0].strip() for b in BAD])
def test_bad_system_entries_give_one_named_error(tmp_path, capsys, extra, message):
    path = write(tmp_path, REQUIRED.replace("A = [[0, 1], [1, -0.5]]\n", "")
                 + ("A = [[0, 1], [1, -0.5]]\n" if not extra.startswith("A =") else "")
                 + extra + "\n")
    assert main(["params", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1, err


@pytest.mark.parametrize("text, message", [
    ('preset = "paper"\n' + REQUIRED, "'preset' and [system] exclude each other"),
    (REQUIRED.replace("kappa0 = 0.4\n", ""), "parameter '[system] kappa0': is required"),
    (REQUIRED.replace("q1 = 0.9", "q1 = 0"), "parameter '[system] q1': must be non-zero"),
    (REQUIRED.replace("B = [[0], [1]]", "B = [[0, 1]]"), "'[system] B': must have shape (2, 1)"),
    (REQUIRED.replace('"pi"]', '"pi", 3]'), "parameter '[system] Ad'"),
    (REQUIRED.replace('"pi"]', '"1/0"]'), "parameter '[system] Ad[0][1]': divides by zero"),
    ("system = 3\n", "'system' must be a section [system]"),
    (REQUIRED.replace("kappa0 = 0.4", "kappa0 = 1e300"),
     "parameter '[system] kappa0': must have magnitude <= 1e+08"),
    (REQUIRED.replace("eps1 = 0.8", "eps1 = 1e300"),
     "parameter '[system] eps1': must have magnitude <= 1e+08"),
    (REQUIRED.replace("eps2 = 1.25", "eps2 = 1e-300"),
     "parameter '[system] eps2': must be >= 1e-08"),
    (REQUIRED.replace("q1 = 0.9", "q1 = -1e300"),
     "parameter '[system] q1': must have magnitude <= 1e+08"),
    (REQUIRED.replace("B = [[0], [1]]", "B = [[0], [1e300]]"),
     "parameter '[system] B': must have magnitude <= 1e+08"),
])
def test_malformed_system_sections(tmp_path, capsys, text, message):
    assert main(["params", "--config", str(write(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1, err


def test_design_assumptions_name_the_keys(tmp_path, capsys):
    """Truths: (A, B) with B = 0 is not controllable; Ad with a real eigenvalue violates
    Assumption 1; a K with A + B K not Hurwitz violates (gstx)."""
    sc = load_config(write(tmp_path, REQUIRED.replace("B = [[0], [1]]", "B = [[0], [0]]")))
    sc.check_design("open")  # the open loop needs nothing
    with pytest.raises(ParameterError, match=r"'\[system\] A, B': must be controllable"):
        sc.check_design("state-feedback")
    sc = load_config(write(tmp_path, REQUIRED.replace('["-pi", 0]', '["-pi", 0.5]')))
    sc.check_design("state-feedback")
    with pytest.raises(ParameterError, match=r"'\[system\] Ad': Assumption 1"):
        sc.check_design("output-feedback")
    sc = load_config(write(tmp_path, REQUIRED + "[design]\nK = [[1.0, 1.0]]\n"))
    with pytest.raises(ParameterError, match=r"'\[design\] K': A \+ B K must be Hurwitz"):
        sc.check_design("state-feedback")
    with pytest.raises(ParameterError, match="loop"):
        sc.check_design("closed")
    # From the command line: one line, exit 2, naming the pair.
    path = write(tmp_path, REQUIRED.replace("B = [[0], [1]]", "B = [[0], [0]]") + SMALL)
    assert main(["simulate", "--config", str(path), "--loop", "state-feedback", "--out",
                 str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "A, B" in err and "controllable" in err and "Traceback" not in err


def test_params_prints_the_system_readably(tmp_path, capsys):
    assert main(["params", "--config", str(write(tmp_path, GENERIC))]) == 0
    text = capsys.readouterr().out
    assert "X in R^2, d in R^2" in text
    for line in ("  f22      0.25*exp(-(x - y))", "  D1       [0.2*x, -0.1]",
                 "  A        [[0, 1], [1, -0.5]]", "  K_poles          [-1, -2]",
                 "  X0               [2, 2]"):
        assert line in text, line


def test_general_defaults_match_the_blade_pattern():
    """Documented: n = 1, m = 2 gives the blade's design and its initial data with S0 = 1."""
    assert general_design(1, 2) == DesignParameters()
    d = general_design(3, 1)
    assert d.K_poles == (-1, -2, -3) and d.L_x_poles == (-5, -6, -7) and d.L_d_poles == (-2,)
    ini = general_initial(3, 1)
    assert ini.X0 == (2, 2, 2) and ini.X_hat_offset == (1, 1, 1) and ini.d0 == (1,)
    sy = MixedSystem(eps1=1, eps2=1, kappa0=1, q0=1, q1=1, A=[[-1]], B=[[1]], C=[[1]],
                     p2=[[0]], q=[[1, 0]], Ad=[[0, 1], [-1, 0]])
    a = Scenario("a", general=sy).initial_values()  # InitialData(): "S0" = 1 for a general system
    b = general_scenario(sy).initial_values()
    assert a["d0"] == pytest.approx(b["d0"]) and a["X0"] == pytest.approx(b["X0"])
    assert InitialData() != general_initial(1, 2)  # same meaning, written differently


# --- the loader's contract under fuzzing --------------------------------------------------
_EXPR = ["x", "y", "sin(", ")", "+", "-", "*", "2", "0.5", "pi", "1j", "__class__", ".", "log(x)"]
_leaf = st.one_of(
    st.integers(-5, 5).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: repr(v) if math.isfinite(v) else str(v)),  # TOML spells nan, inf, -inf
    st.booleans().map(lambda b: "true" if b else "false"),
    st.lists(st.sampled_from(_EXPR), max_size=6).map(lambda t: '"' + "".join(t) + '"'),
)
_value = st.recursive(_leaf, lambda inner: st.lists(inner, max_size=3).map(
    lambda items: "[" + ", ".join(items) + "]"), max_leaves=6)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(entries=st.dictionaries(st.sampled_from([*SYSTEM_KEYS, "f33"]), _value, max_size=5))
def test_any_system_table_gives_a_scenario_or_a_named_error(tmp_path, entries):
    lines = [ln for ln in REQUIRED.splitlines() if ln.split(" = ")[0] not in entries]
    text = "\n".join(lines + [f"{k} = {v}" for k, v in entries.items()]) + "\n"
    try:
        sc = load_config(write(tmp_path, text))
    except (ConfigError, ParameterError) as exc:
        assert "[system]" in str(exc) or "config file" in str(exc)
        return
    assert isinstance(sc, Scenario) and sc.system.n >= 1
