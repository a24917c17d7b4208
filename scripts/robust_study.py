"""The robust digital controller of the real blade (thermobeam.digital.robust): its design and
its convergence in the grid.

    .venv/bin/python scripts/robust_study.py --design        # the stored design (nx 32)
    .venv/bin/python scripts/robust_study.py --grids 48 64   # continuation designs, compared
    .venv/bin/python scripts/robust_study.py --adapt         # grow the training set (below)
    .venv/bin/python scripts/robust_study.py --checks        # the checks of docs/real_blade.md §4

``--design`` designs the ``real-blade`` preset's controller with the default settings and writes
it to thermobeam.digital.robust.STORED_DESIGN (the package's data), which ``thermobeam simulate
--preset real-blade --loop output-feedback`` and the atlas use.  ``--grids`` designs the same
controller on finer grids, each started from the previous grid's gains (a continuation), and
saves to docs/real_blade/robust_grid.json (a continuation runs the last smoothing stage only,
beta = 1e4, for 50 iterations), per grid: the kept modes, the worst training rate,
the relative change of F and L from the previous grid, and the rates of each design on the
nominal plant of every grid.  Each grid's design is saved as it finishes
(docs/real_blade/robust_nx<N>.json), and a rerun reuses it: the study resumes.

``--adapt`` grows the training set where the stored design fails: each round scans E, G and
rho alone over [0.95, 1.05] (step :data:`LINE_STEP`) on the design grid, adds the least stable
point of each line whose rate is above :data:`ADAPT_RATE` to the training set, and redesigns by
continuation from the current gains; it stops when every scanned point is below
:data:`ADAPT_RATE`.  Each round is saved to docs/real_blade/robust_adapt.json (a rerun resumes
from the last round's design, docs/real_blade/robust_adapt_design.json).  It prints the added
plants: written into thermobeam.digital.robust.REFINEMENT_TRAINING (part of DEFAULT_TRAINING),
``--store-adapted`` stores that design as the preset's (it checks that the training sets agree).

``--checks`` prints three checks of the stored design quoted in docs/real_blade.md §4: the bound
on the initial tip displacement any controller can bring back within the actuator limits
(thermobeam.digital.atlas.recoverable_bound) on nx 32, 48 and 72; the rates across the unstable
window in G below its range (nx 64); and the change of F and L after 50 more BFGS iterations on
the design grid itself, the control for the change between grids.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from thermobeam.digital import atlas as da
from thermobeam.digital import lqg as dg
from thermobeam.digital import robust as rb
from thermobeam.io.records import jsonable
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset

START = time.perf_counter()
OUT = Path("docs/real_blade")
#: BFGS iterations of a continuation design (at the last smoothing, beta = 1e4).
CONTINUATION_ITERATIONS = 50
#: Step of the adaptive scan's parameter lines (``--adapt``).
LINE_STEP = 0.0025
#: A scanned plant with a rate above this joins the training set (``--adapt``).
ADAPT_RATE = -2e-3
#: Rounds of ``--adapt`` at most.
ADAPT_ROUNDS = 8


def log(msg: str) -> None:
    print(f"[{time.perf_counter() - START:7.1f}s] {msg}", flush=True)


def design_at(sc, nx: int, initial: rb.RobustDesign | None) -> rb.RobustDesign:
    """The design on grid ``nx`` (saved; reused when its file exists)."""
    # a continuation starts at the coarser grid's optimum: the last smoothing stage only
    settings = rb.RobustSettings(nx=nx, betas=(1e4,), iterations=CONTINUATION_ITERATIONS)
    path = OUT / f"robust_nx{nx}.json"
    if path.exists():
        found = rb.load_design(sc, settings, path)
        if found is not None:
            log(f"nx {nx}: reused {path}")
            return found
    d = rb.design_robust(sc, settings, initial=initial, log=lambda m: log(f"nx {nx}: {m}"))
    rb.save_design(d, path, scenario_name=sc.name)
    log(f"nx {nx}: designed in {d.seconds:.0f} s, worst training rate "
        f"{d.training_rates.max():+.5f}")
    return d


def line_plants() -> list[rb.Perturbation]:
    """E, G and rho alone on [0.95, 1.05], step :data:`LINE_STEP`, nominal left out."""
    n = round(0.1 / LINE_STEP)
    values = [0.95 + i * LINE_STEP for i in range(n + 1) if 2 * i != n]
    return [rb.Perturbation(**{k: v}) for k in ("E", "G", "rho") for v in values]


def _saved_training(path: Path) -> tuple[rb.Perturbation, ...]:
    doc = json.loads(path.read_text())
    return tuple(rb.Perturbation(**q) for q in doc["settings"]["training"])


def _line_rates(ctrl, sc, plants: list[rb.Perturbation], nx: int) -> np.ndarray:
    return np.array(rb.rates_on(ctrl, sc, plants, nx).rates)


def adapt(sc) -> None:
    """``--adapt`` (module docstring)."""
    log_path, design_path = OUT / "robust_adapt.json", OUT / "robust_adapt_design.json"
    doc = json.loads(log_path.read_text()) if log_path.exists() else {"rounds": []}
    rounds = doc["rounds"]
    # a plant enters once: a line whose worst point is already trained gets more iterations
    training = tuple(dict.fromkeys(
        (*rb.DEFAULT_TRAINING, *(rb.Perturbation(**q) for r in rounds for q in r["added"]))))
    settings = rb.RobustSettings(training=training, betas=(1e4,),
                                 iterations=CONTINUATION_ITERATIONS)
    d = None
    if design_path.exists():
        saved = _saved_training(design_path)
        d = rb.load_design(sc, replace(settings, training=saved), design_path)
        if d is not None and saved != training:
            d = rb.design_robust(sc, settings, initial=d, log=log)
            rb.save_design(d, design_path, scenario_name=sc.name)
    if d is None:
        d = rb.load_design(sc)
        if d is None:
            raise SystemExit("no stored design for the preset: run with --design first")
    plants = line_plants()
    third = len(plants) // 3
    while len(rounds) < ADAPT_ROUNDS:
        rates = _line_rates(d.controller, sc, plants, settings.nx)
        worst = [plants[j * third + int(np.argmax(rates[j * third:(j + 1) * third]))]
                 for j in range(3) if rates[j * third:(j + 1) * third].max() > ADAPT_RATE]
        added = [p for p in worst if p not in training]
        log(f"round {len(rounds)}: worst scanned rate {rates.max():+.5f} "
            f"({plants[int(np.argmax(rates))].label}), {int((rates >= 0).sum())} unstable, "
            f"adding {[p.label for p in added]}")
        if not worst:
            break
        training += tuple(added)
        settings = replace(settings, training=training)
        d = rb.design_robust(sc, settings, initial=d, log=log)
        rb.save_design(d, design_path, scenario_name=sc.name)
        rounds.append({"worst_scanned_rate": float(rates.max()),
                       "unstable_scanned": int((rates >= 0).sum()),
                       "added": [p.to_dict() for p in added],
                       "worst_training_rate": float(d.training_rates.max())})
        log_path.write_text(json.dumps(jsonable(doc), indent=1) + "\n")
        log(f"round {len(rounds) - 1}: redesigned in {d.seconds:.0f} s, worst training rate "
            f"{d.training_rates.max():+.5f}")
    # held out: the midpoints of the scanned lines on the design grid, the lines on nx 48
    mid = [rb.Perturbation(**{k: v + LINE_STEP / 2}) for p in plants for k, v in
           p.to_dict().items() if k in ("E", "G", "rho") and v != 1.0 and v < 1.05]
    doc["final"] = {"lines_nx32": float(_line_rates(d.controller, sc, plants, 32).max()),
                    "midpoints_nx32": float(_line_rates(d.controller, sc, mid, 32).max()),
                    "lines_nx48": float(_line_rates(d.controller, sc, plants, 48).max()),
                    "training": [p.to_dict() for p in training]}
    log_path.write_text(json.dumps(jsonable(doc), indent=1) + "\n")
    log(f"worst rates: {doc['final']}")
    log("refinement plants: " + "; ".join(p.label for p in training
                                          if p not in rb.DEFAULT_TRAINING))


def checks(sc) -> None:
    """``--checks`` (module docstring)."""
    d = rb.load_design(sc)
    if d is None:
        raise SystemExit("no stored design for the preset: run with --design first")
    ctrl = d.controller
    units = dg._units(sc)
    lim = np.array(da.ACTUATOR_LIMITS_NM) / np.array([units["torque"], units["moment"]])
    for nx in (32, 48, 72):
        cp = dg.continuous_plant(full_model(sc), nx, inputs=ctrl.model.plant.inputs)
        bound, lam = da.recoverable_bound(cp.A, cp.B, lim, dg.low_mode_state(cp, tip=1.0))
        log(f"nx {nx}: no controller brings back more than {bound:.6e} m of tip "
            f"displacement (unstable mode {lam:.4f})")
    rate = da.rate_function(ctrl, sc, "G", 64)[0]
    log("G on nx 64: " + ", ".join(f"{g:.3f}: {rate(g):+.5f}"
                                   for g in np.linspace(0.90, 0.93, 16)))
    again = rb.design_robust(sc, rb.RobustSettings(betas=(1e4,),
                                                   iterations=CONTINUATION_ITERATIONS), initial=d)
    c = again.controller
    log(f"{CONTINUATION_ITERATIONS} more iterations on nx 32: F changes by "
        f"{np.linalg.norm(c.F - ctrl.F) / np.linalg.norm(ctrl.F):.2e}, L by "
        f"{np.linalg.norm(c.L - ctrl.L) / np.linalg.norm(ctrl.L):.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", action="store_true", help="design and store the nx 32 design")
    ap.add_argument("--grids", type=int, nargs="*", default=[],
                    help="finer grids for the continuation study")
    ap.add_argument("--adapt", action="store_true", help="grow the training set (docstring)")
    ap.add_argument("--checks", action="store_true",
                    help="print the checks of the stored design (docstring)")
    ap.add_argument("--store-adapted", action="store_true",
                    help="store the adapted design as the preset's (docstring)")
    args = ap.parse_args()
    sc = load_preset("real-blade")
    if args.adapt:
        adapt(sc)
        return
    if args.checks:
        checks(sc)
        return
    if args.store_adapted:
        d = rb.load_design(sc, path=OUT / "robust_adapt_design.json")
        if d is None:
            raise SystemExit("the adapted design does not pose the default problem: copy its "
                             "added plants into digital_robust.REFINEMENT_TRAINING first")
        rb.save_design(d, rb.STORED_DESIGN, scenario_name=sc.name)
        log(f"stored {rb.STORED_DESIGN}")
        return
    if args.design:
        d = rb.design_robust(sc, log=log)
        rb.save_design(d, rb.STORED_DESIGN, scenario_name=sc.name)
        log(f"stored {rb.STORED_DESIGN}: worst training rate {d.training_rates.max():+.5f} "
            f"(start {d.start_rates.max():+.5f}), {d.seconds:.0f} s")
    if not args.grids:
        return
    base = rb.load_design(sc)
    if base is None:
        raise SystemExit("no stored design for the preset: run with --design first")
    designs = {32: base}
    prev = base
    for nx in args.grids:
        prev = designs[nx] = design_at(sc, nx, prev)
    grids = sorted(designs)
    rows = []
    for i, nx in enumerate(grids):
        d = designs[nx]
        row = {"nx": nx, "kept_modes": int(d.reduced.eigenvalues.size),
               "worst_training_rate": float(d.training_rates.max()),
               "rates_on_nominal": {}}
        if i:
            p = designs[grids[i - 1]].controller
            row["relative_change_F"] = float(np.linalg.norm(d.controller.F - p.F)
                                             / np.linalg.norm(p.F))
            row["relative_change_L"] = float(np.linalg.norm(d.controller.L - p.L)
                                             / np.linalg.norm(p.L))
        for m in grids:
            row["rates_on_nominal"][str(m)] = rb.rates_on(
                d.controller, sc, (rb.Perturbation(),), m).rates[0]
        rows.append(row)
        log(json.dumps(jsonable(row)))
    (OUT / "robust_grid.json").write_text(json.dumps(jsonable(rows), indent=1) + "\n")
    log(f"saved {OUT / 'robust_grid.json'}")


if __name__ == "__main__":
    main()
