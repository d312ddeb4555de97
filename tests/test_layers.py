"""The package's layers import one way and its modules have no import cycle (README, "The
package is in layers"): read from the source, every ``import ftfc.X`` / ``from ftfc.X import``,
at module level or inside a function."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ftfc"
#: The layers in data-flow order: each may import only itself and those before it (cli and
#: bench are one row of the README's table: the command and the benchmarks it runs).
LAYERS = ("core", "plant", "fdi", "ftc", "analysis", "loop", "experiment", "report", "cli",
          "bench")
RANK = {**{name: i for i, name in enumerate(LAYERS)}, "bench": LAYERS.index("cli")}


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        mod = _module(path)
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("ftfc.")}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                    node.module == "ftfc" or node.module.startswith("ftfc.")):
                found.add(node.module)
                # "from ftfc.fdi import banks": the submodule is the dependency
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    if (PACKAGE.parent / Path(*sub.split("."))).with_suffix(".py").exists():
                        found.add(sub)
        out[mod] = found
    return out


def _layer(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_module_is_in_a_layer():
    stray = [m for m in _imports() if m != "ftfc" and _layer(m) is None and
             m not in ("ftfc.__main__",)]
    assert stray == [], f"modules outside the layers {LAYERS}: {stray}"


def test_layers_import_one_way():
    back = []
    for mod, deps in _imports().items():
        here = _layer(mod)
        if here is None:
            continue
        for dep in deps:
            there = _layer(dep)
            if there is not None and RANK[there] > RANK[here]:
                back.append(f"{mod} imports {dep}")
    assert back == [], "imports running back up the layers:\n" + "\n".join(sorted(back))


def test_no_import_cycle_between_modules():
    imports = _imports()
    graph = {m: {d for d in deps if d in imports} - {m} for m, deps in imports.items()}
    # a package's __init__ re-exporting its modules is not a cycle of theirs
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert cycles == [], "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _compiles(path: Path) -> bool:
    """Whether the module defines a function decorated with ``jit`` (bare or called)."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                f = d.func if isinstance(d, ast.Call) else d
                if isinstance(f, ast.Name) and f.id == "jit":
                    return True
    return False


def test_every_module_with_compiled_functions_is_in_the_cache_fingerprint():
    # ftfc.core.jit keys its on-disk cache of compiled code on the sources in JIT_SOURCES:
    # numba's own cache of a function does not see a change in a callee inlined from another
    # file, so a module left out (fdi/residuals.py, the banks' step inlined into the per-sample
    # step, was until 2026-12-22) could leave stale compiled code after its source changed.
    from ftfc.core.jit import JIT_SOURCES

    compiling = {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py") if _compiles(p)}
    assert compiling <= set(JIT_SOURCES), sorted(compiling - set(JIT_SOURCES))
    assert all((PACKAGE / rel).exists() for rel in JIT_SOURCES)


def test_every_module_whose_constants_are_compiled_in_is_in_the_cache_fingerprint():
    # numba freezes a global number (or tuple, or array) into the compiled code that reads it,
    # so a module whose constants a compiled function reads (ftfc/loop/layout.py: the offsets
    # of a run's fields, read by the per-sample step) changes the compiled code as much as one
    # that defines it: it belongs in JIT_SOURCES too.
    import importlib

    import numpy as np

    from ftfc.core.jit import JIT_SOURCES

    missing = set()
    for rel in JIT_SOURCES:
        tree = ast.parse((PACKAGE / rel).read_text(encoding="utf-8"))
        origin = {}
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ftfc."):
                for a in node.names:
                    origin[a.asname or a.name] = (node.module, a.name)
        read = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and any(
                    isinstance(f := (d.func if isinstance(d, ast.Call) else d), ast.Name)
                    and f.id == "jit" for d in node.decorator_list):
                read |= {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
        for name in read & set(origin):
            module, attr = origin[name]
            value = getattr(importlib.import_module(module), attr)
            if isinstance(value, (int, float, tuple, np.ndarray, np.generic)):
                path = module.removeprefix("ftfc.").replace(".", "/") + ".py"
                if path not in JIT_SOURCES:
                    missing.add(f"{path} ({attr}, read compiled in {rel})")
    assert not missing, sorted(missing)
