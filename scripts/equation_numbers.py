"""Equation numbers of the paper's LaTeX source, as LaTeX would print them.

Usage: ``python scripts/equation_numbers.py PATH/TO/paper.tex`` (the arXiv source of
arXiv:2503.21281; not shipped with this repository).  Prints ``label number section`` for every
numbered equation row, the basis of the table in docs/theory/README.md.

Rules (those of the source's document class): every row of an ``align``/``equation``
environment without ``\\notag``/``\\nonumber`` gets the next number;
``\\setcounter{equation}{0}`` with ``\\renewcommand{\\theequation}{A.\\arabic{equation}}`` restarts
the appendices as A.1, B.1, ...
Comments are stripped first.  Pure Python.
"""

from __future__ import annotations

import re
import sys


def numbers(tex: str) -> list[tuple[str, list[str], str, str]]:
    tex = re.sub(r"(?<!\\)%.*", "", tex)
    prefix, count, section, subsection = "", 0, "", ""
    out = []
    pat = re.compile(r"\\section\*?\{([^}]*)\}|\\subsection\*?\{([^}]*)\}"
                     r"|\\renewcommand\{\\theequation\}\{([A-Z])\.\\arabic\{equation\}\}"
                     r"|\\setcounter\{equation\}\{0\}|\\begin\{(align\*?|equation\*?)\}")
    for m in pat.finditer(tex):
        if m.group(1) is not None:
            section, subsection = m.group(1), ""
        elif m.group(2) is not None:
            subsection = m.group(2)
        elif m.group(3) is not None:
            prefix = m.group(3) + "."
        elif m.group(0).startswith("\\setcounter"):
            count = 0
        else:
            env = m.group(4)
            if env.endswith("*"):
                continue
            body = tex[m.end(): tex.index(f"\\end{{{env}}}", m.end())]
            for row in re.split(r"\\\\", body):
                if not row.strip() or "\\notag" in row or "\\nonumber" in row:
                    continue
                count += 1
                out.append((prefix + str(count), re.findall(r"\\label\{([^}]*)\}", row),
                            section, subsection))
    return out


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    with open(sys.argv[1], encoding="utf-8") as fh:
        rows = numbers(fh.read())
    for num, labels, sec, sub in rows:
        print(f"{','.join(labels) or '-':22s} ({num})  {sec} / {sub}")


if __name__ == "__main__":
    main()
