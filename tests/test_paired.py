"""Paired ranks (docs/protocol.md §8, v1.1): A above B only when the paired bootstrap interval of A − B lies above 0."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.data.datasets import truth_table
from spbench.leaderboard.paired import sp_replicates
from spbench.leaderboard.ranking import RANK_PAIRED, RANK_UNPAIRED, leader_differences, paired_ranks
from spbench.leaderboard.tables import build_tables
from spbench.scoring import stats
from spbench.submission.checks import load_submissions
from spbench.submission.make import make_submission
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


def test_paired_ranks_hand_worked():
    # A is always 0.02 above B (a tight paired difference), C is noise around B.
    rng = np.random.default_rng(0)
    b = rng.normal(0.5, 0.05, size=400)
    reps = np.column_stack([b + 0.02, b, b + rng.normal(0, 0.05, size=400)])
    ranks, beats = paired_ranks(reps)
    assert beats[0, 1] and not beats[1, 0]
    assert not beats[0, 2] and not beats[2, 0] and not beats[2, 1]
    assert ranks == [1, 2, 1]
    lead = leader_differences(reps, reps.mean(axis=0))
    assert lead[0].estimate == 0 and lead[0].low == 0 and lead[0].high == 0  # the leader against itself
    assert lead[1].estimate == pytest.approx(-0.02) and lead[1].high < 0


def test_paired_differs_from_unpaired_where_it_should():
    """Overlapping unpaired intervals (a tie by the old rule), but B is never better: paired ranks separate."""
    rng = np.random.default_rng(1)
    common = rng.normal(0.5, 0.08, size=1000)  # resample-to-resample variation shared by both entries
    reps = np.column_stack([common + 0.01, common])
    lo, hi = np.quantile(reps, [0.025, 0.975], axis=0)
    assert lo[0] < hi[1]  # the unpaired intervals overlap...
    assert paired_ranks(reps)[0] == [1, 2]  # ...the paired difference does not


def _run(base: Path, name: str, flip: int, size: str = "tiny") -> Path:
    """Predictions that are right except on the test samples listed by ``flip`` (every flip-th)."""
    truth = truth_table("graspsynth-v1", "seed0", size=size)
    labels = V1.encode(truth["grasp_type"])
    probs = np.full((len(truth), 13), 0.01)
    wrong = np.zeros(len(truth), bool)
    if flip:
        test = np.flatnonzero(truth["split"].to_numpy() == "test")
        wrong[test[::flip]] = True
    probs[np.arange(len(truth)), np.where(wrong, (labels + 1) % 13, labels)] = 1.0
    probs /= probs.sum(axis=1, keepdims=True)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    run = base / f"{name}-seed0"
    run.mkdir(parents=True)
    frame.to_parquet(run / "predictions.parquet", index=False)
    meta = {
        "name": name,
        "version": "1",
        "parameters": 1,
        "roles": ["edge"],
        "uses_focus_point": True,
        "uses_depth": False,
        "latency_source": "measured",
        "vocabulary": "v1",
    }
    (run / "run.json").write_text(json.dumps({"model": meta}))
    assert (
        main(
            [
                "score",
                str(run / "predictions.parquet"),
                "--dataset",
                "graspsynth-v1",
                "--split",
                "seed0",
                "--size",
                size,
                "--out",
                str(run / "scores"),
                "--bootstrap",
                "50",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    return run


@pytest.fixture(scope="module")
def subs(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("paired")
    for name, flip in (("perfect", 0), ("almost", 7), ("worse", 2)):
        make_submission([_run(base / "runs", name, flip)], base / "subs", authors=["A"], licence="MIT")
    return base / "subs"


def test_replicates_equal_a_plain_loop_over_the_same_draws(subs):
    loaded = load_submissions(subs)
    members = [(s, list(s.seeds)) for s in loaded]
    reps = sp_replicates(members, n_resamples=200, seed=3)
    truth = truth_table("graspsynth-v1", "seed0", size="tiny")
    test = truth[truth["split"] == "test"].sort_values("sample_id")
    plan = stats.make_plan(len(test), clusters=test["object_type"].to_numpy(), n_resamples=200, seed=3)
    labels = V1.encode(test["grasp_type"])
    for e, (sub, _seeds) in enumerate(members):
        preds = pd.read_parquet(sub.path / "seed0" / "predictions.parquet").set_index("sample_id")
        correct = (preds.loc[test["sample_id"], list(V1.ids)].to_numpy().argmax(axis=1) == labels).astype(float)
        for r, idx in enumerate(plan.indices()[:20]):
            assert reps[r, e] == pytest.approx(correct[idx].mean(), abs=1e-12)


def test_table_is_ranked_by_paired_bootstrap_with_differences_to_the_leader(subs):
    loaded = load_submissions(subs)
    paired = build_tables(loaded, paired=sp_replicates)[0]
    unpaired = build_tables(loaded, paired=None)[0]
    default = build_tables(loaded)[0]  # the paired bootstrap is the default: the site's ranking
    assert default.rank_rule == RANK_PAIRED and [(e.name, e.rank) for e in default.entries] == [
        (e.name, e.rank) for e in paired.entries
    ]
    assert paired.rank_rule == RANK_PAIRED and unpaired.rank_rule == RANK_UNPAIRED
    ranks = {e.name: e.rank for e in paired.entries}
    assert ranks["perfect"] == 1 and ranks["almost"] == 2 and ranks["worse"] == 3
    lead = {e.name: e.leader_difference for e in paired.entries}
    assert lead["perfect"].estimate == 0 and lead["worse"].high < 0
    assert all(e.leader_difference is None for e in unpaired.entries)


def test_site_and_csv_carry_the_paired_rule(subs, tmp_path):
    from spbench.leaderboard.build import build_site

    build_site(subs, tmp_path / "site")
    html = (tmp_path / "site" / "index.html").read_text()
    assert "Ranked by paired bootstrap." in html and "Δ leader" in html
    frame = pd.read_csv(tmp_path / "site" / "leaderboard.csv")
    assert set(frame["rank_rule"]) == {RANK_PAIRED}
    assert frame.loc[frame["name"] == "perfect", "difference_to_leader"].item() == 0
