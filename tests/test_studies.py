"""What the commands compute, called from Python (thermobeam.studies.spectrum,
thermobeam.studies.kernels).

Independent truths: the dense eigenvalues (numpy.linalg.eigvals) of the d-off operator the
study reports on; the command line's own output of the same scenario, which must carry the
same numbers (the command only prints and writes what the study returns).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from thermobeam.cli import main
from thermobeam.errors import ParameterError
from thermobeam.examples.plants import generic_output_feedback_scenario
from thermobeam.runs.run import build_plant, design_loop
from thermobeam.studies.kernels import kernels_study, write_kernels
from thermobeam.studies.spectrum import loop_spectra


def _dense_rightmost(A, keep, count):
    A = A.toarray() if hasattr(A, "toarray") else np.asarray(A)
    ev = np.linalg.eigvals(A[np.ix_(keep, keep)])
    return ev[np.argsort(-ev.real)][:count]


@pytest.mark.parametrize("loop", ["open", "state-feedback"])
def test_the_spectra_are_the_dense_eigenvalues_of_the_loop_operator(loop):
    sc = generic_output_feedback_scenario()
    report = loop_spectra(sc, loop, [16, 20], count=3)
    assert [g.nx for g in report.grids] == [16, 20] and report.loop == loop
    assert (report.design_rate is not None) == (loop == "state-feedback")
    for g in report.grids:
        plant = build_plant(sc, nx=g.nx)
        A = plant.operator if loop == "open" else design_loop(sc, loop, plant=plant).controller.A_cl
        truth = _dense_rightmost(A, np.r_[0:plant.layout.d.start], 3)
        # as sets of (real part, |imaginary part|): of a pair cut at the count, either member
        got = sorted((v.real, abs(v.imag)) for v in g.eigenvalues)
        want = sorted((v.real, abs(v.imag)) for v in truth)
        assert np.allclose(got, want, rtol=1e-7, atol=1e-8)


def test_a_bad_grid_is_refused_before_any_work():
    with pytest.raises(ParameterError, match="nx"):
        loop_spectra(generic_output_feedback_scenario(), "open", [16, 2])


def test_the_spectrum_command_prints_the_studys_numbers(capsys):
    assert main(["spectrum", "--preset", "paper", "--nx", "24", "--count", "3"]) == 0
    printed = capsys.readouterr().out
    line = next(ln for ln in printed.splitlines() if ln.startswith("nx ="))
    got = [complex(float(a), float(b))
           for a, b in re.findall(r"([+-][\d.]+)([+-][\d.]+)i", line)]
    from thermobeam.runs.scenario import load_preset

    (g,) = loop_spectra(load_preset("paper"), "open", [24], count=3).grids
    assert np.allclose(got, g.eigenvalues, rtol=0, atol=1e-6)  # printed to 6 decimals


def test_the_kernels_study_writes_what_the_command_writes(tmp_path, capsys):
    from thermobeam.runs.scenario import load_preset

    sc = load_preset("paper").with_overrides({"design": {"kernel_nx": 48}})
    study = kernels_study(sc)
    files = write_kernels(study, tmp_path / "py")
    assert sorted(f.name for f in files) == ["kernel_k.png", "kernel_l.png", "kernel_p.png",
                                             "kernels.nc", "kernels_report.json"]
    assert main(["kernels", "--preset", "paper", "--nx", "48", "--out",
                 str(tmp_path / "cli")]) == 0
    capsys.readouterr()
    cli = json.loads((tmp_path / "cli" / "kernels_report.json").read_text())
    py = json.loads((tmp_path / "py" / "kernels_report.json").read_text())
    assert {k: v for k, v in cli.items() if k != "solve_time_s"} == \
        {k: v for k, v in py.items() if k != "solve_time_s"}
    assert py["final_change"] <= py["tol"] and py["kernel_nx"] == 48
    with pytest.raises(ParameterError, match="'out'"):  # a run is not overwritten unasked
        write_kernels(study, tmp_path / "py")
