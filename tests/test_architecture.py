"""The shape of the code base: modules of one concept, no import circle, a project that speaks of
itself (no tracker numbers or work rounds in any tracked file: history is git's)."""
from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "flexopt"
#: The longest a module may be, in lines; most stay under SHORT.
LONGEST, SHORT = 450, 300


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name)."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that ``name`` imports, by any import statement at any level (inside
    functions and under TYPE_CHECKING too): ``from pkg import sub`` counts as importing pkg.sub
    alone when every name it imports is a submodule."""
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            head = base[:len(base) - node.level + 1] if node.level else []
            module = ".".join(head + ([node.module] if node.module else []))
            subs = [f"{module}.{alias.name}" for alias in node.names if f"{module}.{alias.name}" in modules]
            targets = subs if len(subs) == len(node.names) else [module, *subs]
        else:
            continue
        out.update(t for t in targets if t in modules and t != name)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    group = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        group.append(member)
                        if member == node:
                            break
                    if len(group) > 1:
                        groups.append(sorted(group))
    return groups


def test_modules_are_short():
    lengths = {name: len(path.read_text().splitlines()) for name, path in _modules().items()}
    too_long = {name: n for name, n in lengths.items() if n > LONGEST}
    assert not too_long, f"modules over {LONGEST} lines: {too_long}"
    short = sum(n < SHORT for n in lengths.values())
    assert short > len(lengths) / 2, f"only {short} of {len(lengths)} modules under {SHORT} lines"


def test_no_import_circle():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


#: What speaks of how the project was built rather than of what it is: tracker numbers, numbered
#: work rounds, comparisons against a commit.
HISTORY = re.compile(r"\b(issue|session|round)s?[ -]?#?\d+|\b(against|--base) [0-9a-f]{7,40}\b", re.IGNORECASE)


def _tracked() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / name for name in names]


def test_the_project_speaks_of_itself():
    found = []
    for path in _tracked():
        rel = path.relative_to(ROOT)
        if rel == Path(__file__).relative_to(ROOT):
            continue
        if HISTORY.search(rel.name.replace("-", " ")) or re.search(r"(^|[-_])(session|issue)\d", rel.name):
            found.append(f"{rel} (its name)")
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        found += [f"{rel}:{k}: {line.strip()[:100]}" for k, line in enumerate(text.splitlines(), 1)
                  if HISTORY.search(line)]
    assert not found, "history in tracked files:\n" + "\n".join(found[:40])


def test_every_package_is_installed():
    """pyproject's package list names every package of the source tree: a non-editable install
    leaves out any it does not list."""
    tomllib = pytest.importorskip("tomllib")
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in PACKAGE.rglob("__init__.py")}
    assert found - listed == set()
