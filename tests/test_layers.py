"""The import graph follows the data: samples → split → plugin → predictions → scores → HGN → submission → site.

Every module of ``benchmark/``, ``baselines/``, ``leaderboard/`` and ``spbench/`` sits in one tier of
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
PACKAGES = ("benchmark", "baselines", "leaderboard", "spbench")

#: Tier of each module prefix, in the order the data flows (0 first). Aliases kept for user code
#: (benchmark.routing, benchmark.runner, ...) sit at the end: nothing in the repository imports them.
TIERS: dict[str, int] = {
    # 0: what every stage uses; the package itself (its __init__ holds the version and loads the API lazily)
    "benchmark": 0,
    "benchmark.errors": 0,
    "benchmark.io": 0,
    "benchmark.parallel": 0,
    "benchmark.spawn": 0,
    "benchmark.wording": 0,
    "benchmark.memory": 0,
    "benchmark.devices": 0,
    "benchmark.validation": 0,
    "benchmark.vocabulary": 0,
    "benchmark.latency_measure": 0,
    # 1: the numbers (pure functions on arrays)
    "benchmark.metrics": 1,
    "benchmark.stats": 1,
    "benchmark.calibration": 1,
    "benchmark.hgn.uui": 1,
    "benchmark.hgn.thresholds": 1,
    "benchmark.hgn.latency": 1,
    "benchmark.hgn.mix": 1,
    "benchmark.hgn.routing": 1,
    "benchmark.hgn.inputs": 1,
    "benchmark.hgn.pareto": 1,
    "benchmark.hgn.summary": 1,
    "benchmark.tolerance": 1,
    # 2: every option's default
    "benchmark.config": 2,
    # 3: samples, splits, the predictions and truth tables
    "benchmark.data": 3,
    "benchmark.splits": 3,
    "benchmark.datasets": 3,
    "benchmark.image_cache": 3,
    "benchmark.predictions": 3,
    "benchmark.truth": 3,
    # 4: models and running them
    "benchmark.plugin": 4,
    "benchmark.registry": 4,
    "benchmark.run": 4,
    "benchmark.executors": 4,
    "benchmark.slurm": 4,
    "baselines": 4,
    # 5: one model's scores
    "benchmark.scores_document": 5,
    "benchmark.scoring": 5,
    "benchmark.reports.scores": 5,
    "benchmark.reports.figures": 5,
    "benchmark.reports": 5,
    "benchmark.aggregate": 5,
    "benchmark.compare": 5,
    # 6: the HGN analysis of an edge and a cloud model
    "benchmark.hgn": 6,
    "benchmark.hgn.result": 6,
    "benchmark.hgn.analysis": 6,
    "benchmark.reports.hgn": 6,
    "benchmark.reports.hgn_figures": 6,
    # 7: submissions, their checks, the leaderboard and its site
    "benchmark.verify": 7,
    "benchmark.rescore_cache": 7,
    "benchmark.pair_cache": 7,
    "benchmark.ledger": 7,
    "benchmark.submission": 7,
    "benchmark.submission_meta": 7,
    "benchmark.submission_checks": 7,
    "benchmark.submission_make": 7,
    "benchmark.reproduce": 7,
    "benchmark.pairs": 7,
    "benchmark.paired": 7,
    "benchmark.leaderboard": 7,
    "benchmark.leaderboard_values": 7,
    "benchmark.ranking": 7,
    "leaderboard": 7,
    # 8: the library API and the jobs built on it
    "benchmark.api": 8,
    "benchmark.pipeline": 8,
    "benchmark.demo": 8,
    # 9: the command line, the package front doors, compatibility aliases
    "benchmark.cli": 9,
    "benchmark.__main__": 9,
    "spbench": 9,
    "benchmark.runner": 9,
    "benchmark.routing": 9,
    "benchmark.latency": 9,
    "benchmark.uui": 9,
    "benchmark.thresholds": 9,
    "benchmark.mix": 9,
    "benchmark.reports.hgn_bridge": 9,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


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
            continue  # PEP 562: an old name kept for user code, resolved on use (benchmark.verify.reproduce_submission)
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
        if prefix in TIERS and (n == len(parts) or prefix != "benchmark"):  # benchmark: its __init__ only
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
    fake.write_text("def f():\n    from benchmark.submission import load_submission\n")
    deps = _imports(fake, set(MODULES))
    assert deps == {"benchmark.submission"} and tier_of("benchmark.submission") > tier_of("benchmark.scoring")
