"""The layers of docs/architecture.md, read from the source with ``ast``: imports run downward only,
there are no circles, imports inside functions are for heavy or optional packages only, and the
core and the engines import without the driver's packages (tqdm, matplotlib)."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# folder of the checkout -> the import name it installs as (pyproject.toml, package-dir)
FOLDERS = {"sph": "sph", "reference": "sph.reference", "fast": "sph.fast", "verification": "sph.verification"}
# the layers, lowest first; a module may import from its own layer and the ones below it
LAYERS = [("core", ("sph.core",)), ("engines", ("sph.reference", "sph.fast")), ("driver", ("sph.driver",)),
          ("studies and explain", ("sph.verification", "sph.explain")), ("cli", ("sph.cli",)),
          ("entry point", ("sph.entry",))]
# packages an import inside a function may name: heavy to import, or optional; each such import
# carries a comment saying why it is there
LAZY = ("matplotlib", "numba", "dask", "distributed", "sph.fast", "sph.reference", "sph.cli")


def layer(module: str) -> tuple[int, str]:
    """(rank, the package of its layer) of a project module; the facade ``sph`` sits on top."""
    for rank, (_, packages) in enumerate(LAYERS):
        for package in packages:
            if module == package or module.startswith(package + "."):
                return rank, package
    if module == "sph":
        return len(LAYERS), "sph"
    raise AssertionError(f"{module} is in no layer: add it to LAYERS (and to docs/architecture.md)")


def project_modules() -> dict[str, Path]:
    modules = {}
    for folder, name in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join([name] + parts)] = path
    return modules


def imports(source: str, module: str, known: set[str]) -> list[tuple[str, int, bool, str]]:
    """(imported project module, line, inside a function or class, the line's text) for every import,
    including those under TYPE_CHECKING; ``from package import module`` resolves to the module."""
    tree = ast.parse(source)
    lines = source.splitlines()
    nested = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            nested.update(id(n) for n in ast.walk(node) if n is not node)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(module.split(".")[:-node.level] + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            found.append((target, node.lineno, id(node) in nested, lines[node.lineno - 1]))
    return found


def violations(sources: dict[str, str]) -> list[str]:
    """Every broken rule in a set of modules {name: source}."""
    known = set(sources)
    problems, graph = [], {m: set() for m in sources}
    for module, source in sources.items():
        rank, package = layer(module)
        for target, line, inside, text in imports(source, module, known):
            where = f"{module}:{line}"
            top = target.split(".")[0]
            if top in ("reference", "fast", "verification"):
                problems.append(f"{where}: imports {target}; the installed name is sph.{target}")
                continue
            if inside and not any(target == p or target.startswith(p + ".") for p in LAZY):
                problems.append(f"{where}: imports {target} inside a function (only heavy or optional "
                                f"packages may be, {', '.join(LAZY)})")
            if inside and "#" not in text:
                problems.append(f"{where}: a lazy import of {target} needs a comment saying why")
            if top != "sph":
                continue
            if target == "sph" and module != "sph":
                if rank < 3:
                    problems.append(f"{where}: imports the facade sph (it exports the driver); "
                                    "import the module itself")
                continue
            if target not in known:
                problems.append(f"{where}: imports {target}, which is not a module of the project")
                continue
            graph[module].add(target)
            their_rank, their_package = layer(target)
            if their_rank > rank:
                problems.append(f"{where}: imports {target} from the {LAYERS[their_rank][0]} layer, above "
                                f"its own ({LAYERS[rank][0]})")
            elif their_rank == rank and their_package != package:
                problems.append(f"{where}: imports {target}; {package} and {their_package} share a layer "
                                "and stay independent")
    problems += [f"import circle: {' -> '.join(c)}" for c in circles(graph)]
    return problems


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle through each strongly connected group of modules (Tarjan), if any."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1 or v in graph.get(v, ()):
                out.append(sorted(group) + [sorted(group)[0]])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_imports_run_down_the_layers_without_circles():
    sources = {name: path.read_text() for name, path in project_modules().items()}
    assert len(sources) > 40
    assert violations(sources) == []


@pytest.mark.parametrize("module, source, complaint", [
    ("sph.core.scene", "from sph.driver.run import simulate\n", "above its own"),
    ("sph.reference.forces", "from sph.fast import kernels\n", "stay independent"),
    ("sph.core.state", "def f():\n    from sph.core.scene import Scene  # why\n", "inside a function"),
    ("sph.driver.plotting", "def f():\n    import matplotlib\n", "needs a comment"),
    ("sph.fast.engine", "import fast.kernels\n", "installed name"),
    ("sph.core.state", "import sph\n", "facade"),
    ("sph.driver.run", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from sph.driver.report import x\n",
     "import circle"),
])
def test_the_rules_catch_what_they_forbid(module, source, complaint):
    """The checker is not vacuous: each kind of violation, planted in a copy of the tree, is found."""
    sources = {name: path.read_text() for name, path in project_modules().items()}
    sources[module] = sources[module] + "\n" + source
    if complaint == "import circle":  # report -> run exists only if someone adds it
        sources["sph.driver.report"] += "\nfrom sph.driver.run import simulate\n"
    assert any(complaint in p for p in violations(sources)), violations(sources)


def test_core_and_engines_import_without_the_driver():
    """The core and each engine import with tqdm and matplotlib unavailable, and load no driver module."""
    code = ("import sys\n"
            "sys.modules['tqdm'] = None\n"
            "sys.modules['matplotlib'] = None\n"
            "import sph.core.scene, sph.core.state, sph.core.registry, sph.core.protocol\n"
            "import sph.reference.engine\n"
            "import sph.fast.engine\n"
            "loaded = sorted(m for m in sys.modules if m.startswith('sph.driver'))\n"
            "assert not loaded, loaded\n"
            "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


def test_the_package_installs_one_import_name():
    """pyproject.toml maps every folder of the project into the one import name, sph."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    setuptools = project["tool"]["setuptools"]
    assert all(p == "sph" or p.startswith("sph.") for p in setuptools["packages"])
    assert setuptools["package-dir"] == {name: folder for folder, name in FOLDERS.items() if folder != "sph"}
    packages = {name for name, path in project_modules().items() if path.name == "__init__.py"}
    assert packages == set(setuptools["packages"])
