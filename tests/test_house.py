"""The house rules of the package (docs/architecture.md), checked on the source itself.

- the floors: a module imports only from its own floor or those below (function-level imports
  included), so the folders read as the pipeline and a new floor has one place to go;
- no import circle between modules, function-level imports included;
- the package root holds only `__init__`, errors, atomic writes and the cache;
- no source file over 700 lines;
- the command line's choices are the library's own lists, and it starts without the heavy
  dependencies (torch, SciPy, pandas, matplotlib, UXsim are imported when a command needs them).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
FLOORS = ("data", "network", "sim", "outputs", "env", "learn", "designers", "experiments", "cli")
"""Lowest first; the root modules (errors, atomic, cache) are below them all."""
ROOT_MODULES = {"__init__.py", "errors.py", "atomic.py", "cache.py"}
MAX_LINES = 700


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted((SRC / "transitnet").rglob("*.py")):
        name = ".".join(f.relative_to(SRC).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = f
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, int]]:
    """(module imported, line) for every import of a transitnet module in `path`, wherever it
    stands (module level or inside a function); `from pkg import sub` counts as `pkg.sub`."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.append((sub if sub in MODULES else mod, node.lineno))
    return [(m, line) for m, line in out if m in MODULES and m != name]


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _floor(module: str) -> int:
    parts = module.split(".")
    return FLOORS.index(parts[1]) if len(parts) > 1 and parts[1] in FLOORS else -1


def test_the_floor_plan_covers_every_package():
    packages = {p.name for p in (SRC / "transitnet").iterdir()
                if p.is_dir() and (p / "__init__.py").is_file()}
    assert packages == set(FLOORS)


def test_no_module_imports_from_a_floor_above_it():
    up = [f"{m}:{line} imports {d}" for m, deps in GRAPH.items() for d, line in deps
          if _floor(d) > _floor(m)]
    assert up == []


def test_no_library_module_imports_the_command_line():
    assert [f"{m}:{line}" for m, deps in GRAPH.items() if not m.startswith("transitnet.cli")
            for d, line in deps if d.startswith("transitnet.cli")] == []


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    edges = {m: sorted({d for d, _ in deps}) for m, deps in GRAPH.items()}
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(edges[root]))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(edges[w])))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_circle_function_level_imports_included():
    assert _cycles() == []


def test_the_cycle_finder_finds_a_circle():
    """The check above can fail: a two-module circle added to the graph is found."""
    saved = dict(GRAPH)
    try:
        GRAPH["transitnet.sim.fast"] = saved["transitnet.sim.fast"] + [("transitnet.sim.evaluate", 1)]
        GRAPH["transitnet.sim.evaluate"] = saved["transitnet.sim.evaluate"] + [("transitnet.sim.fast", 1)]
        assert ["transitnet.sim.evaluate", "transitnet.sim.fast"] in _cycles()
    finally:
        GRAPH.clear()
        GRAPH.update(saved)


def test_the_package_root_holds_only_the_shared_foundations():
    assert {p.name for p in (SRC / "transitnet").glob("*.py")} == ROOT_MODULES


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_file_over_700_lines(name):
    n = len(MODULES[name].read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{MODULES[name]}: {n} lines"


def test_command_line_choices_are_the_library_lists():
    from transitnet.cli import options
    from transitnet.data.synthetic import KINDS
    from transitnet.env.construction import INITS, MASK_RULES
    from transitnet.experiments.benchmark import OBJECTIVES
    from transitnet.experiments.training import PRESET_NAMES
    from transitnet.learn.model import NAMED_MODELS
    from transitnet.learn.ppo import PPO_PRESETS
    from transitnet.sim.scenario import ENGINES, MODES

    assert options.MODES == MODES and options.ENGINES == ENGINES
    assert options.INITS == INITS and options.MASK_RULES == MASK_RULES
    assert set(options.MODELS) == set(NAMED_MODELS)
    assert options.OBJECTIVES == tuple(OBJECTIVES)
    assert set(PRESET_NAMES) <= set(PPO_PRESETS)
    assert options.SYNTHETIC_KINDS == KINDS


def test_the_command_line_starts_without_the_heavy_dependencies():
    code = ("import sys, transitnet.cli; print(' '.join(m for m in ('torch', 'scipy', 'pandas', "
            "'matplotlib', 'uxsim') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.strip() == ""
