"""Aggregation over split seeds: mean ± std, and never mixing splits."""

import json

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.data.datasets import truth_table
from spbench.errors import SplitMismatchError
from spbench.scoring.aggregate import aggregate_scores
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


@pytest.fixture(scope="module")
def seed_scores(tmp_path_factory):
    base = tmp_path_factory.mktemp("agg")
    outs = []
    for seed in (0, 1, 2):
        truth = truth_table("graspsynth-v1", f"seed{seed}", size="tiny")
        rng = np.random.default_rng(seed)
        labels = V1.encode(truth["grasp_type"])
        probs = rng.dirichlet(np.ones(13), size=len(truth))
        probs[np.arange(len(truth)), labels] += rng.random(len(truth)) * 2  # better than chance
        probs /= probs.sum(axis=1, keepdims=True)
        frame = pd.DataFrame(probs, columns=list(V1.ids))
        frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
        path = base / f"p{seed}.csv"
        frame.to_csv(path, index=False)
        out = base / f"s{seed}"
        assert (
            main(
                [
                    "score",
                    str(path),
                    "--dataset",
                    "graspsynth-v1",
                    "--split",
                    f"seed{seed}",
                    "--size",
                    "tiny",
                    "--out",
                    str(out),
                    "--bootstrap",
                    "10",
                    "--no-figures",
                    "--calibrators",
                    "temperature",
                ]
            )
            == 0
        )
        outs.append(out)
    return outs


def test_mean_and_std_match_numpy(seed_scores):
    summaries = [json.loads((p / "scores.json").read_text()) for p in seed_scores]
    rows, summary = aggregate_scores(summaries, [str(p) for p in seed_scores])
    sp = [s["semantic_projection_accuracy"]["estimate"] for s in summaries]
    assert summary["semantic_projection_accuracy"]["mean"] == pytest.approx(np.mean(sp))
    assert summary["semantic_projection_accuracy"]["std"] == pytest.approx(np.std(sp, ddof=1))
    assert len({r["split_hash"] for r in rows}) == 3


def test_same_split_twice_and_mixed_sizes_are_errors(seed_scores):
    summary = json.loads((seed_scores[0] / "scores.json").read_text())
    with pytest.raises(SplitMismatchError, match="same split"):
        aggregate_scores([summary, summary], ["a", "b"])
    other = json.loads(json.dumps(summary))
    other["split"]["size"] = "small"
    other["split"]["split_hash"] = "f" * 64
    with pytest.raises(SplitMismatchError, match="different datasets, sizes"):
        aggregate_scores([summary, other], ["a", "b"])


def test_cli(seed_scores, tmp_path, capsys):
    out = tmp_path / "agg.json"
    assert main(["aggregate", *map(str, seed_scores), "--out", str(out)]) == 0
    assert "± " in capsys.readouterr().out
    assert json.loads(out.read_text())["mean_std"]["conventional_accuracy"]["n_seeds"] == 3
    assert (tmp_path / "agg.csv").is_file()
    assert main(["aggregate", *map(str, seed_scores), "--out", str(out)]) == 2
