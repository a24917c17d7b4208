"""The repository stands on its own.

* No tracked (or new, not ignored) text file names a path outside the repository: notes,
  machine-specific absolute paths, files that only existed next to a development checkout.
  Derivations live in docs/theory/, values in scripts/ (docs/theory/README.md).
* Every relative Markdown link resolves to a file inside the repository.
* Every page docs/*.md is linked from README.md; every page docs/theory/*.md from README.md or
  from docs/theory/README.md, which README.md links.
* Every repository path a file names (``docs/usage.md`` in a help text, a script's path in a
  docstring) exists, and every test a file cites as ``tests/test_<module>.py::<test>`` is
  defined there: a renamed file or test cannot leave a stale reference behind.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Written so that this file does not match its own patterns.
OUTSIDE = {
    "a colleague's notes": re.compile(r"shared/(?:notes|seed)|\.\./shared"),
    "a note of the design history": re.compile(r"(?:control|model)[-_ ]audit|feasibility\.md"),
    "a machine path": re.compile(r"/wor[k]/|/hom[e]/\w|/roo[t]/|/User[s]/\w|[A-Za-z]:\\User[s]\\"),
}
BINARY = {".png", ".jpg", ".jpeg", ".gif", ".pdf", ".nc", ".npz", ".npy", ".h5", ".zip", ".gz"}
LINK = re.compile(r"\]\(([^)\s]+)\)")
REPO_PATH = re.compile(
    r"(?<![\w./-])((?:docs|scripts|tests|benchmarks|src)/[\w./-]*\.(?:md|py|toml))\b")
TEST_REF = re.compile(r"(?<![\w./-])(tests/test_\w+\.py)::(\w+)")


def repository_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    files = [ROOT / line for line in out.splitlines() if line]
    return [f for f in files if f.is_file()]


def text_files() -> list[tuple[Path, str]]:
    out = []
    for f in repository_files():
        if f.suffix.lower() in BINARY:
            continue
        data = f.read_bytes()
        if b"\0" in data:
            continue
        try:
            out.append((f, data.decode("utf-8")))
        except UnicodeDecodeError:
            continue
    return out


def test_no_file_names_a_path_outside_the_repository():
    bad = []
    for path, text in text_files():
        for lineno, line in enumerate(text.splitlines(), 1):
            for what, pattern in OUTSIDE.items():
                m = pattern.search(line)
                if m:
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: {what} ({m.group(0)!r})")
    assert not bad, "references outside the repository:\n" + "\n".join(bad)


def test_relative_markdown_links_resolve_inside_the_repository():
    bad = []
    for path, text in text_files():
        if path.suffix != ".md":
            continue
        for target in LINK.findall(text):
            target = target.split("#", 1)[0]
            if not target or re.match(r"[a-z][a-z0-9+.-]*:", target):  # anchor, URL, mailto
                continue
            resolved = (path.parent / target).resolve()
            inside = resolved == ROOT or ROOT in resolved.parents
            if not inside or not resolved.exists():
                bad.append(f"{path.relative_to(ROOT)}: {target}")
    assert not bad, "broken or outside links:\n" + "\n".join(bad)


def _links(page: Path) -> set[Path]:
    out = set()
    for target in LINK.findall(page.read_text(encoding="utf-8")):
        target = target.split("#", 1)[0]
        if target and not re.match(r"[a-z][a-z0-9+.-]*:", target):
            out.add((page.parent / target).resolve())
    return out


def test_every_docs_page_is_linked_from_the_readme():
    readme = _links(ROOT / "README.md")
    theory_index = ROOT / "docs" / "theory" / "README.md"
    assert theory_index.resolve() in readme, "README.md must link docs/theory/README.md"
    theory = _links(theory_index)
    missing = [p for p in sorted((ROOT / "docs").glob("*.md")) if p.resolve() not in readme]
    missing += [p for p in sorted((ROOT / "docs" / "theory").glob("*.md"))
                if p.resolve() not in readme | theory and p != theory_index]
    assert not missing, "pages not linked from README.md (or docs/theory/README.md): " + \
        ", ".join(str(p.relative_to(ROOT)) for p in missing)


def test_every_repository_path_named_in_a_file_exists():
    bad = []
    for path, text in text_files():
        for lineno, line in enumerate(text.splitlines(), 1):
            for target in REPO_PATH.findall(line):
                if not (ROOT / target).exists():
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: {target}")
    assert not bad, "paths that do not exist:\n" + "\n".join(bad)


def test_every_cited_test_exists():
    bad = []
    for path, text in text_files():
        for lineno, line in enumerate(text.splitlines(), 1):
            for target, name in TEST_REF.findall(line):
                source = ROOT / target
                if not source.exists() or not re.search(
                        rf"^(?:def|class) {name}\b", source.read_text(encoding="utf-8"), re.M):
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: {target}::{name}")
    assert not bad, "cited tests that do not exist:\n" + "\n".join(bad)
