"""The package's layers (docs/architecture.md, "Layers"), read from the source with ``ast``: every import
of a cssdf module, module-level or inside a function, resolved to the module it names.

- no module imports a higher layer (a package's ``__init__`` counts as that package's layer);
- the import graph between cssdf modules has no cycle (every import but the ``# lazy:`` ones, and the
  package ``__init__`` files an import runs on the way to its module);
- a cssdf import inside a function carries its reason, ``# lazy: <reason>`` at the end of the import
  line or on the line above, and the reason is one that needs it: an optional dependency (ray, ompl,
  faiss, onnx, clarabel) or import time;
- docs/architecture.md names every module.

The CLI layer (the ``cli/`` package and ``cssdf/__init__.py``, the public surface) may import anything; its
function-local imports carry their reason like every other (import time: ``cssdf --help`` loads no field).
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "cssdf"
DOC = ROOT / "docs" / "architecture.md"

BASE = ("errors", "_arrays", "_io", "_config", "_version", "_numba_cache", "_tables")
CLI = ("cli",)  # the cli/ package, and cssdf/__init__.py
# lowest first: a module may import its own layer and the ranks before it; layers of one rank sit side by
# side and import none of each other (control and build each use a field, neither the other; the MPC's
# screen is planning's sphere-model checks, so control sits above planning; the viewer and the benchmarks
# each read the experiments' runs, neither the other)
RANKS = (
    ("base",),
    ("robots",),
    ("scenes",),
    ("geometry",),
    ("groundtruth",),
    ("data",),
    ("net",),
    ("field",),
    ("planning", "build"),
    ("control",),
    ("experiments",),
    ("bench", "viewer"),
    ("cli",),
)
LAYERS = tuple(name for rank in RANKS for name in rank)
RANK = {name: k for k, rank in enumerate(RANKS) for name in rank}
ORDER = " < ".join("{" + ", ".join(r) + "}" if len(r) > 1 else r[0] for r in RANKS)
LAZY_REASONS = ("ray", "ompl", "faiss", "onnx", "clarabel", "import time")


@dataclass(frozen=True)
class Import:
    module: str  # the importing module
    path: Path
    line: int
    target: str  # the cssdf module it names
    local: bool  # inside a function
    reason: str | None  # the text after ``# lazy:``, if any


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in CLI:
        return "cli"
    if parts[1] in BASE:
        return "base"
    return parts[1]


def _known(name: str) -> str:
    """The longest prefix of ``name`` that is a cssdf module (an imported name is not one)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _lazy_reason(lines: list[str], node: ast.stmt) -> str | None:
    for text in (lines[node.lineno - 1], lines[node.end_lineno - 1], lines[node.lineno - 2] if node.lineno > 1 else ""):
        m = re.search(r"#\s*lazy:(.*)$", text)
        if m and (text is not lines[node.lineno - 2] or text.lstrip().startswith("#")):
            return m.group(1).strip()
    return None


def _imports_of(module: str, path: Path) -> list[Import]:
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []

    def visit(node: ast.AST, local: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                targets = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    source = ".".join(base + ([child.module] if child.module else []))
                else:
                    source = child.module or ""
                targets = [f"{source}.{a.name}" for a in child.names]
            else:
                visit(child, inner)
                continue
            reason = _lazy_reason(lines, child)
            for t in dict.fromkeys(_known(t) for t in targets if t == "cssdf" or t.startswith("cssdf.")):
                out.append(Import(module, path, child.lineno, t, local, reason))

    visit(ast.parse(text, str(path)), False)
    return out


IMPORTS = [imp for m, p in MODULES.items() for imp in _imports_of(m, p)]


def _where(imp: Import) -> str:
    return (
        f"{imp.path.relative_to(ROOT)}:{imp.line}  {imp.module} ({layer(imp.module)}) "
        f"-> {imp.target} ({layer(imp.target)})"
    )


def test_every_module_has_a_layer():
    unknown = sorted(m for m in MODULES if layer(m) not in RANK)
    if unknown:
        pytest.fail(
            "modules in no layer (add them to RANKS and docs/architecture.md):\n" + "\n".join(unknown), pytrace=False
        )


def test_architecture_doc_names_every_module():
    doc = DOC.read_text(encoding="utf-8")
    missing = sorted(str(p.relative_to(SRC)) for p in MODULES.values() if p.name != "__init__.py" and p.name not in doc)
    if missing:
        pytest.fail(f"docs/architecture.md does not name {len(missing)} modules: " + ", ".join(missing), pytrace=False)


def test_local_imports_give_a_reason():
    bad = []
    for i in IMPORTS:
        if not i.local:
            continue
        if i.reason is None:
            bad.append(_where(i) + "  (no '# lazy:' reason)")
        elif not any(re.search(rf"\b{re.escape(r)}\b", i.reason, re.IGNORECASE) for r in LAZY_REASONS):
            bad.append(_where(i) + f"  (reason {i.reason!r} names none of {', '.join(LAZY_REASONS)})")
    if bad:
        pytest.fail(
            f"{len(bad)} function-local imports of cssdf modules without a reason that needs them (hoist them to the "
            "file's head, or say '# lazy: <reason>' on the line or the line above):\n" + "\n".join(bad),
            pytrace=False,
        )


def _allowed(module: str, target: str) -> bool:
    a, b = layer(module), layer(target)
    return (
        a == b or a not in RANK or b not in RANK or RANK[b] < RANK[a]
    )  # a module in no layer: test_every_module_has_a_layer


def test_no_import_of_a_higher_layer():
    bad = [_where(i) for i in IMPORTS if not _allowed(i.module, i.target)]
    if bad:
        pytest.fail(
            f"{len(bad)} imports of a higher layer or a layer beside it ({ORDER}):\n" + "\n".join(bad), pytrace=False
        )


def _graph() -> dict[str, set[str]]:
    """Module -> the cssdf modules importing it runs: what it names, and the package ``__init__`` files
    on the way there that are not its own (the root package's excepted: it runs first, always)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for imp in IMPORTS:
        if imp.reason is not None:
            continue
        graph[imp.module].add(imp.target)
        own = imp.module.split(".")
        parts = imp.target.split(".")
        for k in range(2, len(parts)):
            pkg = ".".join(parts[:k])
            if pkg in MODULES and parts[:k] != own[:k]:
                graph[imp.module].add(pkg)
    for m in graph:
        graph[m].discard(m)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[tuple[list[str], set[str]]]:
    """One cycle through each strongly connected component of more than one module (Tarjan), and the component."""
    index, low, stack, on, comps = {}, {}, [], set(), []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(set(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    cycles = []
    for comp in comps:
        start = min(comp)
        parent: dict[str, str] = {}
        frontier, last = [start], None
        while frontier and last is None:  # breadth first inside the component: the shortest way back to start
            nxt = []
            for v in frontier:
                if start in graph[v]:
                    last = v
                    break
                for w in sorted(graph[v] & comp):
                    if w not in parent and w != start:
                        parent[w] = v
                        nxt.append(w)
            frontier = nxt
        chain = [last]
        while chain[-1] != start:
            chain.append(parent[chain[-1]])
        cycles.append((chain[::-1] + [start], comp))
    return cycles


def test_no_import_cycle():
    graph = _graph()
    lines = {(i.module, i.target): i for i in IMPORTS if i.reason is None}
    report = []
    for cyc, comp in _cycles(graph):
        report.append(" -> ".join(cyc))
        if len(comp) > len(cyc) - 1:
            report.append(f"  (one cycle of a tangle of {len(comp)} modules: {', '.join(sorted(comp))})")
        for a, b in zip(cyc, cyc[1:]):
            imp = lines.get((a, b)) or next(
                (i for (m, t), i in lines.items() if m == a and t.startswith(b + ".")), None
            )
            report.append("    " + (_where(imp) if imp else f"{a} -> {b} (the package's __init__ runs on the way)"))
    if report:
        pytest.fail("import cycles between cssdf modules:\n" + "\n".join(report), pytrace=False)
