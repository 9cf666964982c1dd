"""The import graph follows the data: samples → split → plugin → predictions → scores → HGN → submission → site.

Every module of ``spbench`` (the folders ``benchmark/``, ``baselines/``, ``leaderboard/``) sits in one tier of
:data:`TIERS` (the longest matching prefix), and may import only modules of its own or an earlier tier, at
the top of the module or inside a function. Skipped: ``if TYPE_CHECKING:`` blocks (annotations, not
imports) and a module's PEP 562 ``__getattr__`` (an old name kept for user code, resolved only when asked
for). Nothing imports in a cycle. A new module must be placed in a tier here: where a reader following a
sample id would meet it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The repository's folders and their import names (pyproject.toml's [tool.hatch.build.targets.wheel.sources]).
FOLDERS = {"benchmark": "spbench", "baselines": "spbench.baselines", "leaderboard": "spbench.leaderboard"}

#: Tier of each module prefix, in the order the data flows (0 first).  Each stage is one folder with one
#: tier, so a folder imports only from the folders above it in this list (and the shared root modules).
TIERS: dict[str, int] = {
    # 0: the shared modules at the package root (the face loads the API lazily, in __getattr__)
    "spbench": 0,
    "spbench.version": 0,
    "spbench.errors": 0,
    "spbench.wording": 0,
    "spbench.io": 0,
    "spbench.validation": 0,
    "spbench.vocabulary": 0,
    "spbench.config": 0,
    # 1: running work: pools, spawning, memory and devices, timing
    "spbench.system": 1,
    # 2: frozen splits
    "spbench.splits": 2,
    # 3: samples: GraspSynth, real-data adapters, the image cache
    "spbench.data": 3,
    # 4: the predictions and truth tables
    "spbench.tables": 4,
    # 5: the plugin interface, the runner and the bundled models
    "spbench.plugin": 5,
    "spbench.run": 5,
    "spbench.baselines": 5,
    # 6: one model's scores
    "spbench.scoring": 6,
    # 7: the HGN analysis of an edge and a cloud model
    "spbench.hgn": 7,
    # 8: submissions: checks, re-scoring, reproduction
    "spbench.submission": 8,
    # 9: the leaderboard: tables, ranking, pairs, the site
    "spbench.leaderboard": 9,
    # 10: the library API
    "spbench.api": 10,
    # 11: jobs built on it: the pipeline, the demo, executors
    "spbench.jobs": 11,
    # 12: the command line
    "spbench.cli": 12,
    "spbench.__main__": 12,
}

#: At most this many modules directly under the package root (errors, io, config, version, ...).
MAX_ROOT_MODULES = 12


def _module_name(path: Path) -> str:
    folder, *rest = path.relative_to(ROOT).with_suffix("").parts
    parts = [*FOLDERS[folder].split("."), *rest]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for folder in FOLDERS for p in sorted((ROOT / folder).rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, known: set[str]) -> set[str]:
    """The repository modules ``path`` imports anywhere (top level or in a function), TYPE_CHECKING aside."""
    found: set[str] = set()
    stack: list[ast.AST] = [ast.parse(path.read_text(encoding="utf-8"))]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            continue  # PEP 562: an old name kept for user code, resolved on use
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in known)
        stack.extend(ast.iter_child_nodes(node))
    return {m for m in found if m in known}


def tier_of(module: str) -> int:
    """The tier of the longest prefix of ``module`` in :data:`TIERS`."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in TIERS and (n == len(parts) or prefix != "spbench"):  # spbench: its __init__ only
            return TIERS[prefix]
    raise KeyError(f"{module}: place it in tests/test_layers.py TIERS")


MODULES = _modules()
GRAPH = {m: _imports(p, set(MODULES)) - {m} for m, p in MODULES.items()}


def test_every_module_has_a_tier():
    missing = []
    for m in MODULES:
        try:
            tier_of(m)
        except KeyError:
            missing.append(m)
    assert not missing, f"place these modules in tests/test_layers.py TIERS: {missing}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_reaches_back_upstream(module):
    # a package's own __init__ re-exporting its submodules is not an upstream reach
    later = sorted(d for d in GRAPH[module] if tier_of(d) > tier_of(module) and not d.startswith(module + "."))
    assert not later, f"{module} (tier {tier_of(module)}) imports later tiers: " + ", ".join(
        f"{d} ({tier_of(d)})" for d in later
    )


def test_no_import_cycles():
    """No cycle through package-level names either: a package's __init__ importing its own submodules is fine."""
    edges = {m: {d for d in deps if not d.startswith(m + ".")} for m, deps in GRAPH.items()}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycles.append([*path[path.index(nxt) :], nxt] if nxt in path else [node, nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles[:10])


def test_the_checker_sees_an_upstream_reach(tmp_path):
    """The check itself can fail: a scoring module importing the submission stage is found."""
    fake = tmp_path / "scoring.py"
    fake.write_text("def f():\n    from spbench.submission.checks import load_submission\n")
    deps = _imports(fake, set(MODULES))
    assert deps == {"spbench.submission.checks"}
    assert tier_of("spbench.submission.checks") > tier_of("spbench.scoring.score")


def test_root_holds_a_handful_of_shared_modules():
    root = sorted(p.name for p in (ROOT / "benchmark").glob("*.py"))
    assert len(root) <= MAX_ROOT_MODULES, f"{len(root)} modules at the package root: {root}"


def test_each_folder_is_one_stage():
    """Every module of a stage folder has the folder's tier: the folders are the tiers, made visible."""
    stray = {m: tier_of(m) for m in MODULES if m.count(".") >= 2 and tier_of(m) != tier_of(".".join(m.split(".")[:2]))}
    assert not stray, f"modules whose tier is not their folder's: {stray}"
