"""spbench.hgn is the one home of the HGN code; the old module paths are the same module objects."""

from __future__ import annotations

import importlib

import pytest

MOVED = {
    "spbench.hgn.routing": "spbench.hgn.routing",
    "spbench.hgn.latency": "spbench.hgn.latency",
    "spbench.hgn.uui": "spbench.hgn.uui",
    "spbench.hgn.thresholds": "spbench.hgn.thresholds",
    "spbench.hgn.mix": "spbench.hgn.mix",
    "spbench.hgn.analysis": "spbench.hgn.analysis",
}


@pytest.mark.parametrize("old,new", sorted(MOVED.items()))
def test_the_old_path_is_the_moved_module(old, new):
    assert importlib.import_module(old) is importlib.import_module(new)


def test_the_builtin_latency_profile_is_found_after_the_move():
    from spbench.hgn.latency import builtin_profile_path

    assert builtin_profile_path("paper").is_file()
