"""Run ``thermobeam reproduce`` (default settings, with the design study) and copy its report,
figures and summary into docs/reproduce/ (the netCDF data stay out of the repository).

    python scripts/reproduce_docs.py
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from thermobeam.runs.scenario import load_preset
from thermobeam.studies.reproduce import ReproduceSettings, reproduce

DOCS = Path(__file__).parents[1] / "docs" / "reproduce"


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rep = reproduce(load_preset("paper"), tmp, ReproduceSettings(), log=print)
        DOCS.mkdir(parents=True, exist_ok=True)
        for old in DOCS.glob("*"):
            old.unlink()
        for f in Path(tmp).iterdir():
            if f.suffix in (".md", ".png", ".json"):
                shutil.copy2(f, DOCS / f.name)
    print(f"copied report.md, summary.json and {len(list(DOCS.glob('*.png')))} figures to {DOCS}")
    print(rep.summary.timing)


if __name__ == "__main__":
    main()
