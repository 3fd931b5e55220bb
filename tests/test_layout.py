"""The package's import graph: no circle, and a lower stage never imports a higher one.

Read from the source with ``ast`` (every import statement, also those inside functions and
under ``TYPE_CHECKING``), independently of the package's own code.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "workbench"

#: Pipeline order (DESIGN.md, "Layout"): a module may import only its own stage or lower.
#: errors, durable and data are the foundation every stage may use; viz, notebook and cli
#: are the edges and may use everything; the package __init__ names everything lazily.
STAGES = ["core", "io", "features", "retrieval", "database", "ops", "eval"]
FOUNDATION = {"errors", "durable", "data"}
EDGES = {"viz", "notebook", "cli", "__init__"}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """Workbench modules imported by one module (resolved to the longest known name)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):
                out.add(t)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {m: imports_of(m, p, set(mods)) for m, p in mods.items()}


def stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_the_package_has_the_pipeline_stages() -> None:
    present = {stage(m) for m in modules()}
    assert set(STAGES) <= present, f"missing stages: {set(STAGES) - present}"
    assert present <= set(STAGES) | FOUNDATION | EDGES, (
        f"modules outside the layout: {present - set(STAGES) - FOUNDATION - EDGES}"
    )


def test_no_import_circle() -> None:
    g = graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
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
                circles.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


@pytest.mark.parametrize("lower", STAGES)
def test_a_stage_never_imports_a_higher_one(lower: str) -> None:
    rank = {s: i for i, s in enumerate(STAGES)}
    bad = []
    for mod, deps in graph().items():
        if stage(mod) != lower:
            continue
        for dep in deps:
            s = stage(dep)
            if s in EDGES or (s in rank and rank[s] > rank[lower]):
                bad.append(f"{mod} -> {dep}")
    assert not bad, f"{lower} imports higher stages: {bad}"


def test_foundation_imports_no_stage() -> None:
    bad = [f"{m} -> {d}" for m, deps in graph().items() if stage(m) in FOUNDATION
           for d in deps if stage(d) not in FOUNDATION]
    assert not bad, bad


def test_io_does_not_need_the_body_model() -> None:
    bad = [f"{m} -> {d}" for m, deps in graph().items() if stage(m) == "io"
           for d in deps if d == "workbench.core.body"]
    assert not bad, bad


def test_the_checker_sees_a_planted_circle_and_a_stage_inversion(tmp_path, monkeypatch) -> None:
    """The graph reader itself: a fake package with core -> database and back."""
    fake = tmp_path / "workbench"
    (fake / "core").mkdir(parents=True)
    (fake / "database").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "core" / "__init__.py").write_text("")
    (fake / "database" / "__init__.py").write_text("")
    (fake / "core" / "a.py").write_text("def f():\n    from ..database import b\n")
    (fake / "database" / "b.py").write_text("from ..core.a import f\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    g = graph()
    assert "workbench.database.b" in g["workbench.core.a"]
    assert "workbench.core.a" in g["workbench.database.b"]
    with pytest.raises(AssertionError, match="import circles"):
        test_no_import_circle()
    with pytest.raises(AssertionError, match="core imports higher stages"):
        test_a_stage_never_imports_a_higher_one("core")
