"""What each command does is one library call (issue 22): the API does a manifest run as
`spbench evaluate --manifest` does, writing the same scores, and takes its RunConfig whole."""

from __future__ import annotations

import dataclasses
import inspect
import json

import pytest

import spbench as sp
from spbench.cli import main
from spbench.config import DataConfig
from spbench.errors import InvalidInputError
from tests.test_real_data import make_photo_folder


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    return make_photo_folder(tmp_path_factory.mktemp("photos"))


def _scores(folder):
    """scores.json with the run folder's own path written as RUN."""
    return json.loads((folder / "scores" / "scores.json").read_text().replace(str(folder), "RUN"))


def test_a_manifest_run_through_the_api_scores_as_the_command(photos, tmp_path):
    root = photos.parent
    common = dict(manifest=photos, mapping=root / "grasps.yaml", split_column="split")
    api_run = sp.evaluate(
        "colour-histogram",
        out=tmp_path / "api",
        data=DataConfig(**common),
        vocabulary=root / "cncr3.yaml",
        config=sp.RunConfig(latency_samples=3, progress=False),
        score=sp.ScoreConfig(n_resamples=50, calibrators=("temperature",)),
        figures=False,
    )
    assert api_run.scores is not None and api_run.source["split"] == "column split"
    # the manifest run's split and truth, and the vocabulary named by the mapping, travel with the run
    for name in ("split/split.json", "split/truth.csv", "vocabulary.json"):
        assert (tmp_path / "api" / name).is_file(), name
    code = main(
        [
            "evaluate",
            "colour-histogram",
            "--manifest",
            str(photos),
            "--mapping",
            str(root / "grasps.yaml"),
            "--vocabulary",
            str(root / "cncr3.yaml"),
            "--split-column",
            "split",
            "--out",
            str(tmp_path / "cli"),
            "--bootstrap",
            "50",
            "--calibrators",
            "temperature",
            "--latency-samples",
            "3",
            "--no-figures",
            "--quiet",
        ]
    )
    assert code == 0
    assert _scores(tmp_path / "api") == _scores(tmp_path / "cli")
    assert sp.load_run(tmp_path / "api").vocabulary.name == "cncr3"


def test_data_config_refuses_two_sources(tmp_path, capsys):
    with pytest.raises(InvalidInputError, match=r"pass one of --dataset, --manifest or --samples"):
        DataConfig(dataset="graspsynth-v1", samples=tmp_path / "s.csv")
    with pytest.raises(InvalidInputError, match=r"--mapping and --split-column go with --manifest"):
        DataConfig(dataset="graspsynth-v1", split_column="x")
    args = ["evaluate", "uniform", "--samples", str(tmp_path / "s.csv"), "--split-column", "x"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 2
    assert "error: --mapping and --split-column go with --manifest" in capsys.readouterr().err


def test_run_config_is_passed_whole_to_the_runner():
    """api.evaluate hands RunConfig's fields to the runner as they are: each must be one of its keywords."""
    from spbench.run import evaluate as run_model

    keywords = set(inspect.signature(run_model).parameters)
    fields = {f.name for f in dataclasses.fields(sp.RunConfig)}
    assert fields <= keywords, f"RunConfig fields the runner does not take: {sorted(fields - keywords)}"


def test_every_command_calls_a_public_function():
    """The functions the commands call are the public surface (spbench.__all__)."""
    for name in (
        "evaluate",
        "merge_runs",
        "score_files",
        "compare_files",
        "aggregate",
        "make_submission",
        "validate_submissions",
        "compute_hgn_pairs",
        "build_leaderboard",
    ):
        assert name in sp.__all__ and callable(getattr(sp, name)), name
