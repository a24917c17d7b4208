"""The digital LQG of docs/digital_control.md on two variants of the real blade, to measure what
would have to change for it to hold robustly (docs/digital_control.md, "What would have to
change").

    .venv/bin/python scripts/digital_variants.py     # about 4 minutes on one core

(a) a clamped root with the Hamilton-consistent tip heat sign (5 unstable modes, all below the
Nyquist frequency of h = 0.1; disk torque only: a clamped root has no moment input);
(b) the preset's root with a loss factor of 1e-3 (9 unstable modes up to 17.6; disk torque and
root moment).  Each through scripts/digital_study.variant_study on nx 32, 48, 72; saves
docs/real_blade/digital_variants.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import digital_study as study

from thermobeam.io.records import jsonable
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset

VARIANTS = {
    "clamped root, Hamilton tip sign, disk torque": (
        {"model": {"root": "clamped"}, "choices": {"tip_heat_sign": "hamilton"}},
        "disk-torque"),
    "paper root, loss factor 1e-3, disk torque + root moment": (
        {"damping": {"loss_factor": 1e-3}}, "disk-torque+root-moment"),
}
OUT = Path(__file__).resolve().parents[1] / "docs" / "real_blade" / "digital_variants.json"


def main() -> None:
    out = {}
    for label, (overrides, inputs) in VARIANTS.items():
        sc = load_preset("real-blade").with_overrides(overrides)
        study.log("===", label)
        out[label] = study.variant_study(inputs, [32, 48, 72], sc, full_model(sc))
    OUT.write_text(json.dumps(jsonable(out), indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
