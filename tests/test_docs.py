"""The repository's documents speak for themselves: no words of the process that built them, every
relative link resolves, and BENCHMARKS.md is a report of every benchmark ``seal_bench.py all``
runs (``scripts/bench_all.py``), as that program writes it."""

import re
from pathlib import Path

import bench_all
import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted([*ROOT.glob("*.md"), *ROOT.glob("seal_*/README*.md")])
PROCESS_WORDS = re.compile(
    r"\bsessions?\b|\bthe issue\b|\bissue #?\d|\bDESIGN\.md\b|\bH-[A-Z]{3,}\b", re.IGNORECASE
)
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_documents_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in DOCS}
    assert {"README.md", "BENCHMARKS.md", "seal_msgs_py/README.md"} <= names


@pytest.mark.parametrize("doc", DOCS, ids=[p.relative_to(ROOT).as_posix() for p in DOCS])
def test_no_process_words_and_links_resolve(doc):
    text = doc.read_text()
    words = sorted({m.group(0) for m in PROCESS_WORDS.finditer(text)})
    assert not words, f"{doc.relative_to(ROOT)}: {words}"
    broken = [
        m.group(1)
        for m in LINK.finditer(text)
        if "://" not in m.group(1) and not (doc.parent / m.group(1)).exists()
    ]
    assert not broken, f"{doc.relative_to(ROOT)}: links to missing files {broken}"


def test_benchmarks_md_reports_every_benchmark():
    report = bench_all.read_report(ROOT / "BENCHMARKS.md")
    assert report is not None, (
        "BENCHMARKS.md has no embedded report: run seal_bench.py all --markdown"
    )
    missing = [n for n in bench_all.chosen() if n not in report["benchmarks"]]
    assert not missing, (
        f"BENCHMARKS.md lacks {missing}: run seal_bench.py all --only ... --markdown --update"
    )
    md = (ROOT / "BENCHMARKS.md").read_text()
    for name, row in report["benchmarks"].items():
        assert f"## `{name}`" in md and row["command"] in md, name
        assert len(row["load_avg_before"]) == 3 and row.get("date"), name
    assert "`px4`" in md  # its numbers, or how to run it
