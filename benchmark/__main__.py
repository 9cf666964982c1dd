"""``python -m benchmark``: the ``spbench`` command (for environments without the console script)."""

from benchmark.cli import run

run()
