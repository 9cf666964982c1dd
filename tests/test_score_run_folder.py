"""One route, one answer (issue 25, point 3): a run folder carries everything needed to re-score it.

``spbench score RUN`` (and :func:`spbench.api.score_run_folder`) reads the run's split, vocabulary and
truth and writes a scores.json byte-identical to the one ``spbench evaluate`` wrote; HGN on two runs
is ``spbench score EDGE_RUN --cloud CLOUD_RUN``.  A truth table without its split says what it
could not know; unknown grasp names are counted in rows, with the ``--vocabulary`` hint.
"""

from __future__ import annotations

import json
import shutil

import pytest
from click.testing import CliRunner
from test_real_data import make_photo_folder

import spbench.api as api
from spbench.cli import cli, main


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two runs on the photo folder's own split column: evaluate through the API (what the CLI calls)."""
    from spbench.config import DataConfig, RunConfig, ScoreConfig

    root = tmp_path_factory.mktemp("rescore")
    labels = make_photo_folder(root / "photos")
    data = DataConfig(manifest=labels, mapping=root / "photos" / "grasps.yaml", split_column="split")
    common = dict(
        data=data,
        config=RunConfig(latency_samples=3, progress=False),
        score=ScoreConfig(n_resamples=20, calibrators=("temperature",)),
        figures=False,
    )
    edge, cloud = root / "runs" / "edge", root / "runs" / "cloud"
    api.evaluate("colour-histogram", out=edge, **common)
    api.evaluate("uniform", out=cloud, options={"vocabulary": str(root / "photos" / "cncr3.yaml")}, **common)
    return {"root": root, "edge": edge, "cloud": cloud}


def _quick():
    return ["--bootstrap", "20", "--calibrators", "temperature", "--no-figures"]


def test_score_run_folder_gives_the_same_scores_as_evaluate(runs, tmp_path):
    edge = runs["edge"]
    written = (edge / "scores" / "scores.json").read_bytes()
    out = tmp_path / "again"
    assert main(["score", str(edge), *_quick(), "--out", str(out)]) == 0
    assert (out / "scores.json").read_bytes() == written
    # into the run's own scores/ folder (the default --out of a run folder), replacing them
    assert main(["score", str(edge), *_quick(), "--force"]) == 0
    assert (edge / "scores" / "scores.json").read_bytes() == written


def test_score_run_folder_api(runs, tmp_path):
    from spbench.config import ScoreConfig

    config = ScoreConfig(n_resamples=20, calibrators=("temperature",))
    result = api.score_run_folder(runs["edge"], config=config, out=tmp_path / "api", figures=False)
    assert (tmp_path / "api" / "scores.json").read_bytes() == (runs["edge"] / "scores" / "scores.json").read_bytes()
    assert result.summary["split"]["split_hash"]
    import spbench as sp

    assert sp.score_run_folder is api.score_run_folder  # the public face


def test_hgn_on_two_runs_needs_only_cloud(runs, tmp_path):
    out = tmp_path / "hgn"
    code = main(["score", str(runs["edge"]), "--cloud", str(runs["cloud"]), *_quick(), "--out", str(out)])
    assert code == 0
    scores = json.loads((out / "scores.json").read_text())
    assert scores["hgn"]["latency_source"] in ("measured", "mixed")  # the runs' latency.json, no flag
    # the photos' truth has groups: the HGN bootstrap resamples groups, and its report says so
    assert scores["bootstrap"]["clusters"] == "group"
    assert scores["hgn"]["bootstrap"]["unit"] == "group"
    (report,) = out.rglob("*report*.md")
    assert "resampling **groups**" in report.read_text()


def test_truth_without_its_split_says_what_it_could_not_know(runs, tmp_path):
    edge = runs["edge"]
    truth = tmp_path / "truth.csv"
    shutil.copy(edge / "split" / "truth.csv", truth)
    result = CliRunner().invoke(
        cli,
        [
            "score",
            str(edge / "predictions.parquet"),
            "--truth",
            str(truth),
            "--vocabulary",
            str(edge / "vocabulary.json"),
            *_quick(),
            "--out",
            str(tmp_path / "s"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "split" in result.output and "not known" in result.output.lower()


def test_unknown_grasp_types_count_rows_and_hint_the_vocabulary(runs, tmp_path, capsys):
    import pandas as pd

    edge = runs["edge"]
    truth = edge / "split" / "truth.csv"
    code = main(["score", str(edge / "predictions.parquet"), "--truth", str(truth), *_quick(), "--out", str(tmp_path)])
    assert code != 0
    err = " ".join(capsys.readouterr().err.split())
    frame = pd.read_csv(truth)
    from spbench.vocabulary import load_vocabulary

    rows = int((~frame["grasp_type"].isin(load_vocabulary("v1").ids)).sum())  # independent count of rows
    assert f"in {rows} rows of {len(frame)}" in err, err
    assert f"--vocabulary {edge / 'vocabulary.json'}" in err


def test_score_help_shows_true_defaults():
    result = CliRunner().invoke(cli, ["score", "--help"], terminal_width=200)
    text = " ".join(result.output.split())
    # before: "--split [default: seed0]", though with --truth no split is recorded
    assert "[default: seed0]" not in text
    assert "with --dataset, default seed0" in text and "no split hash" in text


def test_graspsynth_tiny_run_scores_the_same_again(tmp_path):
    from spbench.config import RunConfig, ScoreConfig

    run = tmp_path / "tiny"
    config = ScoreConfig(n_resamples=20, calibrators=("temperature",))
    api.evaluate(
        "uniform",
        dataset="graspsynth-v1",
        size="tiny",
        out=run,
        config=RunConfig(latency_samples=0, progress=False),
        score=config,
        figures=False,
    )
    written = (run / "scores" / "scores.json").read_bytes()
    assert main(["score", str(run), "--no-figures", "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "scores.json").read_bytes() == written
    # the run's recorded options are the default; options given on the command line win
    assert main(["score", str(run), "--no-figures", "--bootstrap", "30", "--out", str(tmp_path / "b30")]) == 0
    assert json.loads((tmp_path / "b30" / "scores.json").read_text())["bootstrap"]["n_resamples"] == 30


def test_cli_evaluate_then_score_run_gives_identical_bytes(runs, tmp_path):
    # the "Done when" of issue 25: `spbench evaluate` on the photo manifest, then `spbench score RUN`
    photos = runs["root"] / "photos"
    run = tmp_path / "cli-run"
    args = ["--manifest", str(photos / "labels.csv"), "--mapping", str(photos / "grasps.yaml")]
    args += ["--split-column", "split"]
    quick = ["--bootstrap", "20", "--calibrators", "temperature", "--latency-samples", "0", "--no-figures", "--quiet"]
    assert main(["evaluate", "colour-histogram", *args, *quick, "--out", str(run)]) == 0
    assert main(["score", str(run), "--no-figures", "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "scores.json").read_bytes() == (run / "scores" / "scores.json").read_bytes()
    # without --force the run's own scores are not replaced
    assert main(["score", str(run), "--no-figures"]) != 0
