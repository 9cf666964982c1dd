"""benchmark.hgn is the one home of the HGN code; the old module paths are the same module objects."""

from __future__ import annotations

import importlib

import pytest

MOVED = {
    "benchmark.routing": "benchmark.hgn.routing",
    "benchmark.latency": "benchmark.hgn.latency",
    "benchmark.uui": "benchmark.hgn.uui",
    "benchmark.thresholds": "benchmark.hgn.thresholds",
    "benchmark.mix": "benchmark.hgn.mix",
    "benchmark.reports.hgn_bridge": "benchmark.hgn.analysis",
}


@pytest.mark.parametrize("old,new", sorted(MOVED.items()))
def test_the_old_path_is_the_moved_module(old, new):
    assert importlib.import_module(old) is importlib.import_module(new)


def test_the_builtin_latency_profile_is_found_after_the_move():
    from benchmark.hgn.latency import builtin_profile_path

    assert builtin_profile_path("paper").is_file()
