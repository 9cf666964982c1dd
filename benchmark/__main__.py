"""``python -m spbench``: the ``spbench`` command (for environments without the console script)."""

from spbench.cli import run

run()
