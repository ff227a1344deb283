"""The codebase's habits, checked: lint and format (ruff), types on the core (mypy),
no import cycle between modules, no function over 100 lines, no issue numbers in code.

Each is a contract of the repository, not of the physics: a new engineer can read and
change the core only while these hold, so the suite keeps them."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "fmu_build", "hydraulics_c")
MAX_FUNCTION_LINES = 100


def _tool(name: str) -> list[str]:
    """A tool of the [test] extra, run as a module of the interpreter that runs the tests."""
    return [sys.executable, "-m", name]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_ruff_lint_is_clean():
    r = _run(_tool("ruff") + ["check", "--no-cache", "."])
    assert r.returncode == 0, r.stdout + r.stderr


def test_ruff_format_is_clean():
    r = _run(_tool("ruff") + ["format", "--check", "--no-cache", "."])
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_strict_on_the_core():
    """The files mypy checks (strict) are listed once, in pyproject.toml [tool.mypy]."""
    r = _run(_tool("mypy") + ["--no-incremental"])
    assert r.returncode == 0, r.stdout + r.stderr


def _python_files():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def test_no_function_over_100_lines():
    long = []
    for path in _python_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "functions over 100 lines:\n" + "\n".join(long)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports_of(path: Path, module: str) -> set[str]:
    """Modules of our packages that ``module`` imports, at any depth of the file (function-level
    imports count: a cycle closed inside a function is still a cycle)."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_package else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found.update(f"{target}.{a.name}" for a in node.names)
    return found


def _import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in _python_files()}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for target in _imports_of(path, name):
            # the longest of our modules that the import names
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name and not name.startswith(target + "."):
                deps.add(target)
        graph[name] = deps
    return graph


def test_no_import_cycle():
    graph = _import_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def strongconnect(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_fmu_build_uses_only_public_names_of_cosim():
    bad = []
    for path in sorted((ROOT / "fmu_build").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cosim"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                private += [p for p in (node.module or "").split(".") if p.startswith("_")]
                if private:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.module}: {private}")
    assert not bad, "fmu_build imports private names of cosim:\n" + "\n".join(bad)


_HISTORY = re.compile(r"\b(issue|issues)\s+#?\d+|\bwave\s+\d+\b", re.IGNORECASE)


def test_no_issue_numbers_in_code():
    """History lives in git: no 'issue 11' in comments, docstrings or help texts."""
    hits = []
    for pkg in (*PACKAGES, "tests", "scripts", "models"):
        for path in sorted((ROOT / pkg).rglob("*")):
            if path.suffix not in (".py", ".c", ".h", ".toml") or path == Path(__file__):
                continue
            for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                if _HISTORY.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "history in code (it belongs in git):\n" + "\n".join(hits)
