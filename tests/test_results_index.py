"""results/README.md indexes results/: every file there is listed, and every results/ path a doc cites exists.

A file is listed when its path relative to results/ (or a folder above it) appears in README.md as a
code span of its own (`name`, `folder/`). Cited paths are the matches of ``results/[A-Za-z0-9_./-]+`` in
README.md, results/README.md, docs/*.md and results/*.md; a match that goes on as a template or a glob
(``results/model_<name>.md``, ``results/mpc_fill_la_panda_h1{,_b}``, ``results/mpc_*``) must be the
start of some path under results/.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
INDEX = RESULTS / "README.md"

_SPAN = re.compile(r"`([^`\s]+)`")
_CITED = re.compile(r"(?<![A-Za-z0-9_./-])results/[A-Za-z0-9_./-]+")
_TEMPLATE = "<{*["  # a cited path followed by one of these is a pattern, not a path
_TRAILING = ".,;:!?)]}'\"`"


def _files() -> list[str]:
    return sorted(p.relative_to(RESULTS).as_posix() for p in RESULTS.rglob("*") if p.is_file() and p != INDEX)


def _listed() -> set[str]:
    names = set()
    for span in _SPAN.findall(INDEX.read_text(encoding="utf-8")):
        name = span.strip().rstrip(",")
        if name.startswith("results/"):
            name = name[len("results/") :]
        name = name.strip("/")
        if name:
            names.add(name)
    return names


def _is_listed(rel: str, listed: set[str]) -> bool:
    parts = rel.split("/")
    return any("/".join(parts[:k]) in listed for k in range(1, len(parts) + 1))


def _citing_docs() -> list[Path]:
    docs = [ROOT / "README.md", INDEX, *sorted((ROOT / "docs").glob("*.md")), *sorted(RESULTS.glob("*.md"))]
    return [d for d in dict.fromkeys(docs) if d.is_file()]


def _citations(text: str):
    """(path, is_pattern) per results/ path cited in ``text``, trailing punctuation stripped."""
    for m in _CITED.finditer(text):
        path = m.group(0).rstrip(_TRAILING)
        following = text[m.end() : m.end() + 1]
        pattern = following != "" and following in _TEMPLATE and m.group(0) == path
        yield path.rstrip("/") if not pattern else path, pattern


def _exists(path: str, pattern: bool, everything: list[str]) -> bool:
    if not pattern:
        return (ROOT / path).exists()
    prefix = path[len("results/") :]
    return any(f.startswith(prefix) for f in everything)


def test_every_results_file_is_listed_in_the_index():
    assert INDEX.is_file(), "results/README.md is missing"
    listed = _listed()
    missing = [f for f in _files() if not _is_listed(f, listed)]
    assert not missing, f"files under results/ not listed in results/README.md: {missing}"


def test_every_cited_results_path_exists():
    everything = [p.relative_to(RESULTS).as_posix() + ("/" if p.is_dir() else "") for p in RESULTS.rglob("*")]
    broken = []
    for doc in _citing_docs():
        for path, pattern in _citations(doc.read_text(encoding="utf-8")):
            if path != "results" and not _exists(path, pattern, everything):
                broken.append(f"{doc.relative_to(ROOT)}: {path}")
    assert not broken, f"results/ paths cited but not in the tree: {sorted(set(broken))}"


def test_the_citation_pattern_is_robust():
    cites = list(
        _citations(
            "see results/latency.md, and results/mpc_<robot>.md; (results/mpc_fill_la_panda_h1{,_b}). "
            "Also `results/culling_routes.md`."
        )
    )
    assert cites == [
        ("results/latency.md", False),
        ("results/mpc_", True),
        ("results/mpc_fill_la_panda_h1", True),
        ("results/culling_routes.md", False),
    ]
    assert _is_listed("mpc_la_now_planar2/mpc_planar2.jsonl", {"mpc_la_now_planar2"})
    assert not _is_listed("mpc_la_now_planar2_h50/mpc_planar2.jsonl", {"mpc_la_now_planar2"})
