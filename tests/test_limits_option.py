"""``evaluate --limit KEY=VALUE``: the model process's caps from the command line reach the runner (run.json)."""

from __future__ import annotations

import json
import os

import pytest

from spbench.cli import main
from spbench.config import RunConfig

#: A quick run of `uniform` on GraspSynth tiny, unscored; each test adds its --limit options and --out.
UNIFORM_TINY = [
    "evaluate",
    "uniform",
    "--dataset",
    "graspsynth-v1",
    "--size",
    "tiny",
    "--split",
    "seed0",
    "--no-score",
    "--quiet",
]


def test_limit_options_reach_the_run_record(tmp_path, monkeypatch):
    monkeypatch.delenv("SPBENCH_LIMITS", raising=False)
    out = tmp_path / "run"
    code = main(
        [
            *UNIFORM_TINY,
            "--limit",
            "processes=64",
            "--limit",
            "features=8",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    sandbox = json.loads((out / "run.json").read_text())["sandbox"]
    if sandbox["kind"] == "none":  # this machine cannot build the sandbox: the run must say so, and why
        if os.environ.get("SPBENCH_REQUIRE_SANDBOX") == "1":
            pytest.fail(f"SPBENCH_REQUIRE_SANDBOX=1 but the model process was not sandboxed: {sandbox}")
        assert sandbox["reason"]
        return
    assert sandbox["limits"]["processes"] == 64 and sandbox["limits"]["features_per_sample"] == 8


def test_a_bad_limit_is_refused_before_the_run(tmp_path):
    code = main(
        [
            *UNIFORM_TINY,
            "--limit",
            "memroy=8G",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert code == 2
    assert not (tmp_path / "run" / "predictions.parquet").exists()


def test_the_default_is_the_environments():
    assert RunConfig().limits == ()
