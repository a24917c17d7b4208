"""thermobeam.robustness.diagnostic: the chains' closed forms against the semi-discrete spectra,
exact
transport eigenvalues and a recomputation from Table I; the verdicts' logic; the command line.

Independent truths: (1) a pure transport loop of the general class has the exact eigenvalues
lambda_k = (ln q1 + i pi (2k + 1)) / (eps1 + eps2) (method of characteristics, written out
here); (2) the high-frequency eigenvalues of the blade's plants, computed by eigvals of the
semi-discrete operator (no closed form involved), lie on the predicted abscissas; (3) the
paper's q1 recomputed from Table I in this file.
"""

from __future__ import annotations

import numpy as np
import pytest

import thermobeam as tb
from thermobeam.cli import main
from thermobeam.errors import ParameterError
from thermobeam.model.blade import EB_CANTILEVER_ROOT, Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.plant.timoshenko import TimoshenkoModel, full_timoshenko_plant
from thermobeam.robustness.diagnostic import (
    Actuation,
    diagnose,
    full_chains,
    slender_chain,
    unstable_spectrum,
)
from thermobeam.runs.run import build_plant
from thermobeam.runs.scenario import general_scenario


def _transport(q1: float) -> tb.MixedSystem:
    """The general class with every coupling off: two transports, a stable disk and tip ODE."""
    return tb.MixedSystem(eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.0, q1=q1, c0=-1.0,
                          A=[[-1.0]], B=[[0.0]], C=[[0.0]], p2=[[0.0]], q=[[1.0]],
                          Ad=[[0.0]])


def _chain_modes(lam: np.ndarray, T: float, q1: float, w_max: float) -> np.ndarray:
    """The distance of each exact chain eigenvalue with |Im| < w_max to the computed ones."""
    k = np.arange(-40, 40)
    exact = (np.log(q1) + 1j * np.pi * (2 * k + 1)) / T
    exact = exact[np.abs(exact.imag) < w_max]
    return np.array([np.min(np.abs(lam - e)) for e in exact])


@pytest.mark.parametrize("q1", [0.5, 2.0])
def test_transport_chain_is_exact(q1):
    sc = general_scenario(_transport(q1), simulation={"nx": 64})
    chain = slender_chain(sc)
    assert chain.round_trip_time == pytest.approx(2.05)
    assert chain.gain == pytest.approx(q1)
    assert chain.abscissa == pytest.approx(np.log(q1) / 2.05, rel=1e-14)
    plant = build_plant(sc)
    keep = np.r_[0:plant.layout.d.start]
    lam = np.linalg.eigvals(np.asarray(plant.operator)[np.ix_(keep, keep)])
    dist = _chain_modes(lam, 2.05, q1, w_max=20.0)
    assert dist.size >= 10 and dist.max() < 1e-6, dist


def test_transport_verdicts_follow_the_gain():
    weak = diagnose(general_scenario(_transport(0.5)), (24, 36))
    assert weak.spectrum.count == (0, 0) and weak.spectrum.converged
    (v,) = weak.verdicts
    assert v.actuation is Actuation.DISK_TORQUE and v.possible and v.bandwidth is None
    strong = diagnose(general_scenario(_transport(2.0)), (24, 36, 48))
    assert strong.spectrum.growing and not strong.spectrum.converged
    (v,) = strong.verdicts
    assert not v.possible and v.limiting_chain == "transverse"


def test_paper_blade_q1_from_table_one():
    # Table I, recomputed here: eps = rho/(k'G) in the Euler-Bernoulli time scale is
    # beta1^4 E I / (k' G* A L^2); r0 = (s + Q2)/(s - Q2); q1 = r0 exp(k1/s) (Q2 = k1 = 1).
    E, G, A, I, kp = 200e9, 77.5e9, 0.005, 0.00013876, 0.53066
    s = np.sqrt(EB_CANTILEVER_ROOT**4 * E * I / (kp * G * A))
    q1 = (s + 1) / (s - 1) * np.exp(1 / s)
    chain = slender_chain(tb.load_preset("paper"))
    assert chain.gain == pytest.approx(q1, rel=1e-12)
    assert chain.abscissa == pytest.approx(np.log(q1) / (2 * s), rel=1e-12)


def test_paper_blade_high_frequency_spectrum_on_the_abscissa():
    sc = tb.load_preset("paper")
    a = slender_chain(sc).abscissa
    plant = build_plant(sc, nx=96)
    keep = np.r_[0:plant.layout.d.start]
    lam = np.linalg.eigvals(np.asarray(plant.operator)[np.ix_(keep, keep)])
    # The bounded couplings shift the modes by O(1/omega): the distance shrinks up the band.
    low = lam[(lam.imag > 20) & (lam.imag < 30)]
    high = lam[(lam.imag > 80) & (lam.imag < 130)]
    assert high.size >= 15
    assert np.abs(high.real - a).max() < 3e-3
    assert np.abs(high.real - a).max() < np.abs(low.real - a).max()


def test_full_plant_two_chains_in_the_spectrum():
    # Viscous damping and a root damper (k = 0.3 m) move both chains; the resolved band
    # (100, 150) of nx 128 must lie on the two predicted lines and nowhere else.
    m0 = TimoshenkoModel.from_blade(Blade())
    mo = m0.with_(alpha=0.05, root_damping=0.3 * m0.m)
    cw, cp = full_chains(mo)
    s, m = mo.s, mo.m
    kr = 0.3
    assert cw.abscissa == pytest.approx(
        (np.log((s + mo.Q2) / (s - mo.Q2)) + (mo.k1 - 0.05 * mo.eps) / s) / (2 * s))
    assert cp.abscissa == pytest.approx((np.log((1 - kr) / (1 + kr)) - 0.05 * m) / (2 * m))
    plant = full_timoshenko_plant(mo, make_grid("chebyshev", 128))
    lam = np.linalg.eigvals(np.asarray(plant.A)[np.ix_(plant.keep, plant.keep)])
    band = lam[(lam.imag > 100) & (lam.imag < 150)]
    to_w, to_p = np.abs(band.real - cw.abscissa), np.abs(band.real - cp.abscissa)
    assert np.all(np.minimum(to_w, to_p) < 0.03)
    assert (to_w < 0.03).sum() >= 10 and (to_p < 0.03).sum() >= 5
    assert abs(band.real[to_w < 0.03].mean() - cw.abscissa) < 0.01
    assert abs(band.real[to_p < 0.03].mean() - cp.abscissa) < 0.01


def test_full_plant_undamped_rotation_chain_is_neutral():
    _, cp = full_chains(TimoshenkoModel.from_blade(Blade()))
    assert cp.gain == 1.0 and cp.abscissa == 0.0 and not cp.strongly_stable
    clamped = full_chains(TimoshenkoModel.from_blade(Blade(), root="clamped"))[1]
    assert clamped.root_reflection == -1.0 and clamped.gain == 1.0


def test_kelvin_voigt_removes_the_chains():
    mo = TimoshenkoModel.from_blade(Blade()).with_(tau=1e-3)
    for c in full_chains(mo):
        assert c.gain == 0.0 and c.abscissa == -1e3 and c.strongly_stable


def test_verdicts_on_the_full_blade():
    # A flow that damps (k1, Q2 < 0), so that only the rotation chain is in question.
    sc = tb.load_preset("paper").with_overrides({
        "scenario": {"k1": -0.05, "k2": 0.0, "Q1": 0.0, "Q2": -0.05},
        "model": {"kind": "timoshenko"}})
    d = diagnose(sc, (24, 32))
    by = {v.actuation: v for v in d.verdicts}
    # undamped rotation wave: gain 1, no proper law, no second actuator, can make it robust
    for act in (Actuation.DISK_TORQUE, Actuation.DISK_AND_ROOT_MOMENT):
        assert not by[act].possible and by[act].limiting_chain == "rotation"
    # the passive matched damper absorbs it; what remains is the finite unstable set
    damper = by[Actuation.DISK_AND_PASSIVE_DAMPER]
    assert damper.limiting_chain is None
    assert d.chains[0].strongly_stable


def test_unstable_spectrum_checks_its_grids():
    with pytest.raises(ParameterError, match="nx"):
        unstable_spectrum(tb.load_preset("paper"), (2,))
    with pytest.raises(ParameterError, match="nx"):
        unstable_spectrum(tb.load_preset("paper"), ())


def test_params_prints_the_verdict(capsys):
    assert main(["params", "--preset", "paper", "--diagnostic-nx", "24", "32"]) == 0
    out = capsys.readouterr().out
    assert "chain transverse gain 17.0403" in out
    assert "abscissa +1.09764" in out
    assert "disk-torque" in out and "delay-robust design cannot exist" in out
    assert "growing with the grid" in out


def test_params_names_a_bad_grid_flag(capsys):
    assert main(["params", "--preset", "paper", "--diagnostic-nx", "2"]) == 2
    assert "--diagnostic-nx" in capsys.readouterr().err


def test_real_blade_preset_is_the_sourced_blade():
    # The preset's numbers are the flow module's (piston theory) and the documented choices.
    from thermobeam.model.flow import piston_coefficients, real_blade_flow

    sc = tb.load_preset("real-blade")
    assert sc.model.kind == "timoshenko" and sc.model.mu is None
    assert sc.blade.damping.loss_factor == 1e-4 and sc.blade.scenario.c == 0.0
    want = piston_coefficients(real_blade_flow(), sc.blade).as_scenario()
    for key, value in want.items():
        assert getattr(sc.blade.scenario, key) == value
    assert sc.blade.scenario.k1 < 0  # piston theory damps


def test_flow_table_sets_the_coefficients_and_excludes_them():
    from thermobeam.errors import ConfigError

    sc = tb.load_preset("real-blade")
    denser = sc.with_overrides({"flow": {"density": 2 * sc.flow.density}})
    assert denser.blade.scenario.k1 == pytest.approx(2 * sc.blade.scenario.k1, rel=1e-12)
    with pytest.raises(ConfigError, match=r"\[scenario\] k1"):
        sc.with_overrides({"flow": {"mach": 2.0}, "scenario": {"k1": 1.0}})
    assert sc.with_overrides({"scenario": {"k1": 1.0}}).flow is None
    with pytest.raises(ConfigError, match="required"):
        tb.load_preset("paper").with_overrides({"flow": {"mach": 2.0}})


def test_kelvin_voigt_is_refused_on_the_slender_plant():
    # The slender plant would drop it silently: every way to run it refuses, naming the key.
    from thermobeam.runs.run import simulate_scenario

    sc = tb.load_preset("real-blade").with_overrides({"model": {"kind": "slender"}})
    with pytest.raises(ParameterError, match=r"\[damping\] loss_factor"):
        sc.check_model("open")
    with pytest.raises(ParameterError, match=r"\[damping\] loss_factor"):
        simulate_scenario(sc, "open", t_final=0.1)
    with pytest.raises(ParameterError, match=r"\[damping\] loss_factor"):
        diagnose(sc, (24, 32))
    sc.with_overrides({"damping": {"loss_factor": 0.0}}).check_model("open")  # viscous is fine


ENVELOPE_SPEC = """
name = "tiny-envelope"
[base]
preset = "real-blade"
[base.model]
kind = "slender"
[base.simulation]
nx = 48
[run]
kind = "diagnostic"
loop = "open"
model = "timoshenko"
[[axis]]
key = "scenario.k1"
values = [0.0, 1.0]
[[axis]]
key = "scenario.k2"
values = [0.0, 1.0]
zip = true
[[axis]]
key = "scenario.Q1"
values = [0.0, 1.0]
zip = true
[[axis]]
key = "scenario.Q2"
values = [0.0, 1.0]
zip = true
[[axis]]
key = "damping.loss_factor"
values = [0.0, 3e-3]
[[axis]]
key = "run.mu"
values = [0.343]
"""


def test_envelope_is_a_campaign(tmp_path, capsys):
    # The envelope runs on the campaign engine (kind "diagnostic") and its grid reads the store;
    # the values are checked against the closed forms and against diagnose() directly.
    import xarray as xr

    from thermobeam.robustness.diagnostic import envelope_grid

    spec = tmp_path / "env.toml"
    spec.write_text(ENVELOPE_SPEC)
    store, fig = tmp_path / "env.zarr", tmp_path / "env.png"
    argv = ["envelope", str(spec), "--store", str(store), "--figure", str(fig), "--workers",
            "1", "--quiet"]
    assert main(argv) == 0 and fig.stat().st_size > 0
    assert "4 of 4 points done" in capsys.readouterr().out
    with xr.open_zarr(store) as ds:
        grid = envelope_grid(ds).load()
    assert dict(grid.sizes) == {"flow_scale": 2, "loss_factor": 2, "mu": 1}
    assert (grid["possible"].sel(loss_factor=0.0) == 0).all()  # neutral or amplifying chains
    paper = grid.sel(flow_scale=1.0, loss_factor=0.0, mu=0.343)
    assert float(paper["round_trip_gain"]) == pytest.approx(17.04, rel=1e-3)
    kv = grid.sel(flow_scale=0.0, loss_factor=3e-3, mu=0.343)
    direct = diagnose(tb.load_preset("real-blade").with_overrides({
        "scenario": {"k1": 0.0, "k2": 0.0, "Q1": 0.0, "Q2": 0.0},
        "damping": {"loss_factor": 3e-3}, "model": {"mu": 0.343}}), (32, 48)).summary()
    assert bool(kv["possible"]) and direct.possible
    assert float(kv["chain_abscissa"]) == pytest.approx(-1 / 3e-3)
    assert float(kv["bandwidth"]) == pytest.approx(direct.bandwidth, rel=1e-9)
    assert int(kv["unstable_count"]) == direct.unstable_count
    # A rerun resumes: nothing is computed again, and the figure is not overwritten unasked.
    assert main(argv) == 2 and "--figure" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0


def test_envelope_grid_refuses_another_store():
    import xarray as xr

    from thermobeam.robustness.diagnostic import envelope_grid

    with pytest.raises(ParameterError, match="not an envelope campaign"):
        envelope_grid(xr.Dataset({"x": ("case", [1.0])}))
    with pytest.raises(ParameterError, match="kind 'margins'"):
        envelope_grid(xr.Dataset({"x": ("case", [1.0])}, attrs={"campaign_kind": "margins"}))


def test_simulate_stores_the_diagnostic_in_summary_json(tmp_path):
    # summary.json carries the same record as diagnose() (closed-form chain: q1 of the system).
    import json

    cfg = tmp_path / "small.toml"
    cfg.write_text("[simulation]\nnx = 16\n")
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(cfg), "--t-final", "0.05", "--dt-out", "0.01",
                 "--out", str(out), "--no-figures", "--quiet"]) == 0
    d = json.loads((out / "summary.json").read_text())["diagnostic"]
    assert d["model"] == "slender"
    assert d["round_trip_gain"] == pytest.approx(tb.load_preset("paper").system.q1)
    assert d["verdicts"][0]["actuation"] == "disk-torque" and not d["verdicts"][0]["possible"]


def test_clamped_root_has_no_moment_actuation_and_the_root_is_a_model_key():
    sc = tb.load_preset("real-blade").with_overrides({"model": {"root": "clamped"}})
    d = diagnose(sc, (24, 32))
    assert [v.actuation for v in d.verdicts] == [Actuation.DISK_TORQUE]
    assert d.chains[1].root_reflection == 0.0  # Kelvin-Voigt: no chain whatever the root
    with pytest.raises(ParameterError, match=r"\[model\] root"):
        tb.load_preset("paper").with_overrides({"model": {"root": "clamped"}})
    with pytest.raises(ParameterError, match=r"\[model\] root"):
        tb.load_preset("real-blade").with_overrides({"model": {"root": "hinge"}})


def test_envelope_refuses_another_campaign_before_any_work(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(ENVELOPE_SPEC.replace('kind = "diagnostic"', 'kind = "spectrum"')
                    .replace('model = "timoshenko"\n', ""))
    store = tmp_path / "s.zarr"
    assert main(["envelope", str(spec), "--store", str(store), "--figure",
                 str(tmp_path / "f.png"), "--quiet"]) == 2
    assert "kind 'spectrum'" in capsys.readouterr().err and not store.exists()


def test_the_paper_observer_on_the_real_blade_names_q1():
    # Q1 = 0 (no sourced tip force) makes C = 2 s Q1/(s + Q2) = 0: the paper's observer cannot
    # see X; the error names the key that decides it.
    sc = tb.load_preset("real-blade")
    with pytest.raises(ParameterError, match=r"\[scenario\] Q1") as info:
        sc.check_design("output-feedback")
    assert "C = 2 s Q1/(s + Q2)" in str(info.value)
