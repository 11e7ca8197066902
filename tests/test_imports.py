"""The packages under vospoof_companion/ form layers: no package imports one that imports it back,
directly or around a longer loop (a cycle ties their tests, their reuse and their start-up together)."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "vospoof_companion"


def package_graph(root: Path = ROOT) -> dict[str, dict[str, set[str]]]:
    """package -> imported package -> the files that import it (every import, at any depth of the file)."""
    packages = {p.name for p in root.iterdir() if (p / "__init__.py").exists()}
    graph: dict[str, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for path in root.rglob("*.py"):
        parts = path.relative_to(root).parts
        if len(parts) < 2:
            continue  # cli.py, __main__.py: above every package
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                bits = name.split(".")
                if len(bits) > 1 and bits[0] == root.name and bits[1] in packages and bits[1] != parts[0]:
                    graph[parts[0]][bits[1]].add(str(path.relative_to(root)))
    return graph


def cycles(graph: dict[str, dict[str, set[str]]]) -> list[list[str]]:
    """The strongly connected components of more than one package (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_package_imports_itself_back():
    graph = package_graph()
    loops = cycles(graph)
    detail = [
        f"{a} -> {b} ({', '.join(sorted(graph[a][b]))})" for c in loops for a in c for b in graph[a] if b in c
    ]
    assert not loops, "import cycles between packages:\n" + "\n".join(detail)


def test_a_cycle_is_found(tmp_path):
    """The check itself: a loop of three packages, and one through a function-level import."""
    pkg = tmp_path / "vospoof_companion"
    for name, body in {
        "a": "from vospoof_companion.b.x import f\n",
        "b": "import vospoof_companion.c.x\n",
        "c": "def g():\n    from vospoof_companion.a import x\n",
        "d": "from vospoof_companion.a.x import f\n",
    }.items():
        (pkg / name).mkdir(parents=True)
        (pkg / name / "__init__.py").write_text("")
        (pkg / name / "x.py").write_text(body)
    assert cycles(package_graph(pkg)) == [["a", "b", "c"]]
