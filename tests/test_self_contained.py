"""The product is self-contained: it cites its own docs, never a document a user's clone lacks."""

from __future__ import annotations

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _product_files():
    yield ROOT / "README.md"
    for folder, pattern in (("src", "*.py"), ("src", "*.json"), ("src", "*.toml"), ("docs", "*.md")):
        yield from (ROOT / folder).rglob(pattern)


def test_no_spec_citations():
    offenders = []
    for path in _product_files():
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\bSPEC\b", line) or "../shared" in line:
                offenders.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()}")
    assert not offenders, "citations of a document users do not have:\n" + "\n".join(offenders)


def test_benchmark_doc_exists_and_covers_its_sections():
    text = (ROOT / "docs" / "BENCHMARK.md").read_text(encoding="utf-8")
    for section in ("§1", "§2", "§3", "§4", "§5", "§6", "§7"):
        assert f"## {section}" in text


def test_no_merge_conflict_markers():
    offenders = []
    for path in list(_product_files()) + list((ROOT / "tests").rglob("*.py")):
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if line.startswith(("<<<<<<< ", ">>>>>>> ")) or line == "=======":
                offenders.append(f"{path.relative_to(ROOT)}:{lineno}")
    assert not offenders, "unresolved merge conflict markers: " + ", ".join(offenders)
