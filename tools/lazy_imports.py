"""List the function-local imports under ``benchmark/`` and ``spbench/`` that do not say why they are lazy.

The rule (issue 12): imports sit at the top of a module unless an optional extra needs them lazily, an import
cycle forces it, or keeping ``import spbench`` / ``spbench --help`` cheap is the point; then a comment starting
``# lazy:`` on the import, or on the line above a run of consecutive imports, says why.

    python tools/lazy_imports.py [PATH ...]     # exit status 1 when one lacks its reason
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARK = "# lazy:"


def unexplained(path: Path) -> Iterator[tuple[int, str]]:
    """(line, source) of each function-local import in ``path`` without a ``# lazy:`` reason."""
    lines = path.read_text(encoding="utf-8").splitlines()
    tree = ast.parse("\n".join(lines), filename=str(path))
    for func in ast.walk(tree):
        if not isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for body in _bodies(func):
            run: list[ast.stmt] = []
            for stmt in [*body, None]:
                if isinstance(stmt, ast.Import | ast.ImportFrom):
                    run.append(stmt)
                    continue
                if run and not _explained(run, lines):
                    yield from ((s.lineno, lines[s.lineno - 1].strip()) for s in run)
                run = []


def _bodies(func: ast.AST) -> Iterator[list[ast.stmt]]:
    """Every statement list inside ``func`` (its body, branches, handlers), not those of nested functions."""
    stack = [func]
    while stack:
        node = stack.pop()
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            block = getattr(node, field, None)
            if isinstance(block, list) and block and isinstance(block[0], ast.stmt):
                yield block
            if isinstance(block, list):
                stack.extend(
                    b for b in block if isinstance(b, ast.AST) and not isinstance(b, ast.FunctionDef | ast.ClassDef)
                )


def _explained(run: list[ast.stmt], lines: list[str]) -> bool:
    first = run[0].lineno
    last = max(s.end_lineno or s.lineno for s in run)
    window = lines[first - 2 : last] if first >= 2 else lines[:last]
    return any(MARK in line for line in window)


def main(paths: list[str]) -> int:
    roots = [Path(p) for p in paths] or [ROOT / "benchmark"]
    files = sorted(f for r in roots for f in ([r] if r.is_file() else r.rglob("*.py")))
    found = [(f, n, src) for f in files for n, src in unexplained(f)]
    for f, n, src in found:
        print(f"{f.relative_to(ROOT) if f.is_relative_to(ROOT) else f}:{n}: {src}")
    if found:
        print(f"{len(found)} function-local imports without a '{MARK}' reason", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
