"""pybullet prints "pybullet build time: …" from C (on stderr) when imported; spbench
keeps it off both streams, so `--quiet` runs stay quiet (issue 25, point 7)."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("pybullet")

SCRIPT = """
import sys
from spbench.data.render import Renderer, pybullet_module
with Renderer() as renderer:
    pass
pybullet_module()
print("done")
"""


def test_importing_pybullet_through_the_renderer_prints_nothing():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True)
    assert out.stdout == "done\n"
    assert "build time" not in out.stderr


def test_both_streams_still_work_after_the_import(capfd):
    from spbench.data.render import pybullet_module

    print("before", flush=True)
    print("err before", file=sys.stderr, flush=True)
    pybullet_module()
    print("after", flush=True)
    print("err after", file=sys.stderr, flush=True)
    captured = capfd.readouterr()
    assert captured.out.endswith("before\nafter\n")
    assert captured.err.endswith("err before\nerr after\n")
