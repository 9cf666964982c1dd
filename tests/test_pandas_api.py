"""Results as pandas, and one ranking for the site and the API (issue 23).

``ScoreResult.to_frame()``, ``spbench.load_run(path)``, ``spbench.load_leaderboard(path)``,
``spbench.compare_files(a, b)``; the committed submissions built into a site rank the same on its
index page, in its leaderboard.csv (``load_leaderboard``) and through
``build_tables(load_submissions(...))`` (one ranking path: build_tables' paired default).
"""

from __future__ import annotations

import inspect
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import spbench as sp
from spbench.errors import InvalidInputError
from spbench.jobs.demo import write_demo_inputs
from spbench.leaderboard.build import build_site
from spbench.leaderboard.paired import sp_replicates
from spbench.leaderboard.ranking import RANK_PAIRED
from spbench.leaderboard.tables import build_tables
from spbench.scoring.score import HEADLINE_ACCURACIES, SIDE_OF_SPLIT
from spbench.submission.checks import load_submissions

ROOT = Path(__file__).resolve().parents[1]
SUBMISSIONS = ROOT / "submissions"
VALID = ROOT / "tests" / "plugins" / "valid.py"
CONFIG = sp.ScoreConfig(n_resamples=50)


# ---------------------------------------------------------------------------------------- the site
class _RankTables(HTMLParser):
    """table id -> [(model name, rank)] of every ranked table of an index page (its rank cells' data-value)."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[tuple[str, int]]] = {}
        self._table: str | None = None
        self._rank: int | None = None
        self._in_model = self._in_link = False
        self._name = ""

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        classes = (a.get("class") or "").split()
        if tag == "table" and "board" in classes and (a.get("id") or "").endswith("-table"):
            self._table = a["id"].removesuffix("-table")
        elif self._table is None:
            return
        elif tag == "tr":
            self._rank, self._name = None, ""
        elif tag == "td" and "rank" in classes and a.get("data-value"):  # the chance row's rank cell is empty
            self._rank = int(a["data-value"])
        elif tag == "th" and "model" in classes:
            self._in_model = True
        elif tag == "a" and self._in_model:
            self._in_link = True

    def handle_data(self, data):
        if self._in_link:
            self._name += data

    def handle_endtag(self, tag):
        if tag == "a":
            self._in_link = False
        elif tag == "th":
            self._in_model = False
        elif tag == "tr" and self._table is not None and self._rank is not None:
            self.tables.setdefault(self._table, []).append((self._name.strip(), self._rank))
        elif tag == "table":
            self._table = None


def index_ranks(site: Path) -> dict[str, list[tuple[str, int]]]:
    parser = _RankTables()
    parser.feed((site / "index.html").read_text(encoding="utf-8"))
    return parser.tables


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The committed submissions built into a site (about 20 s on 2 cores)."""
    out = tmp_path_factory.mktemp("site") / "site"
    build_site(SUBMISSIONS, out)
    return out


def test_load_leaderboard_ranks_are_the_index_pages(site):
    frame = sp.load_leaderboard(site)
    assert isinstance(frame, pd.DataFrame) and str(frame["rank"].dtype) == "Int64"
    assert (frame["rank_rule"] == RANK_PAIRED).all()  # every committed entry publishes its predictions
    shown = index_ranks(site)
    assert shown and set(shown) == set(frame["table"])
    for table, rows in frame.groupby("table", sort=False):
        assert list(zip(rows["name"], rows["rank"].astype(int))) == shown[table], table
    main = frame[frame["kind"] == "main"]
    ranks = main["rank"].tolist()
    assert ranks[0] == 1 and ranks[1] > 1 and len(set(ranks)) > 1  # a leader and a ranking (issue 23: 1, 1, 1)
    assert sp.load_leaderboard(site / "leaderboard.csv").equals(frame)


def test_the_python_route_ranks_as_the_site(site):
    """build_tables(load_submissions(...)) is the site's ranking: same ranks, same rule, per table."""
    tables = build_tables(load_submissions(SUBMISSIONS))
    site_frame = sp.load_leaderboard(site)
    assert [t.id for t in tables] == list(dict.fromkeys(site_frame["table"]))
    for table in tables:
        # the failure of issue 23: "disjoint intervals (no published predictions)" while every entry published them
        assert table.rank_rule == RANK_PAIRED, table.id
        rows = site_frame[site_frame["table"] == table.id]
        assert [(e.name, e.rank) for e in table.entries] == list(zip(rows["name"], rows["rank"].astype(int)))


def test_one_ranking_path_for_the_site_and_the_api():
    """The site ranks through build_tables' default; a second, diverging path would have to change it."""
    assert inspect.signature(build_tables).parameters["paired"].default is sp_replicates
    source = inspect.getsource(build_site)
    assert "build_tables(submissions, ledger=entries)" in source and "paired=" not in source


def test_load_leaderboard_names_what_is_missing(tmp_path):
    with pytest.raises(InvalidInputError, match=r"no leaderboard.csv.*sp.build_leaderboard"):
        sp.load_leaderboard(tmp_path)


# ---------------------------------------------------------------------------------------- scores
@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_demo_inputs(tmp_path_factory.mktemp("demo") / "demo")


def test_score_result_to_frame_has_a_row_per_calibrator_and_side(demo):
    result = sp.score_files(demo.edge, truth=demo.truth, config=CONFIG)
    frame = result.to_frame()
    calibrators = ["raw", *CONFIG.calibrators]
    assert list(zip(frame["calibrator"], frame["side"])) == [(c, s) for c in calibrators for s in ("seen", "unseen")]
    assert frame.columns[:4].tolist() == ["calibrator", "side", "split", "n"]
    for name in calibrators:
        for split, side in SIDE_OF_SPLIT.items():
            row = frame[(frame["calibrator"] == name) & (frame["side"] == side)].iloc[0]
            entry = result.summary["calibration"][name]["sides"][side]
            assert row["split"] == split and row["n"] == result.summary["n"][split]
            assert row["expected_calibration_error"] == entry["expected_calibration_error"]
            assert row["expected_calibration_error_high"] == entry["expected_calibration_error_interval"]["high"]
            assert row["brier_score"] == entry["brier_score"] and row["available"]
    for key in HEADLINE_ACCURACIES:
        assert (frame[key] == result.summary[key]["estimate"]).all()
        assert (frame[f"{key}_low"] == result.summary[key]["low"]).all()
    raw_unseen = frame[(frame["calibrator"] == "raw") & (frame["side"] == "unseen")].iloc[0]
    assert raw_unseen["accuracy"] == pytest.approx(raw_unseen["semantic_projection_accuracy"])


def test_an_unavailable_calibrator_is_a_row_with_its_reason(demo, tmp_path):
    frame_in = pd.read_parquet(demo.edge).drop(columns=["features"])
    edge = tmp_path / "edge.parquet"
    frame_in.to_parquet(edge)
    frame = sp.score_files(edge, truth=demo.truth, config=CONFIG).to_frame()
    density = frame[frame["calibrator"] == "density_aware"]
    assert len(density) == 2 and not density["available"].any()
    assert density["reason"].str.contains("features").all() and density["brier_score"].isna().all()


# ---------------------------------------------------------------------------------------- runs
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path_factory.mktemp("cache")))
        out = tmp_path_factory.mktemp("runs") / "valid"
        run = sp.evaluate(
            f"{VALID}:ValidModel",
            dataset="graspsynth-v1",
            size="tiny",
            out=out,
            config=sp.RunConfig(progress=False, latency_samples=3),
            score=CONFIG,
            figures=False,
        )
        yield run


def test_load_run_reads_back_what_evaluate_wrote(tiny_run):
    loaded = sp.load_run(tiny_run.out)
    assert isinstance(loaded, sp.RunFolder) and loaded.out == tiny_run.out
    assert loaded.model == "test-valid" and loaded.metadata["spec"].endswith("valid.py:ValidModel")
    assert loaded.metadata["dataset"]["size"] == "tiny" and loaded.latency is not None
    assert len(loaded.predictions) == tiny_run.run.n_samples
    assert loaded.predictions.columns[0] == "sample_id"
    assert list(loaded.predictions.columns[1:14]) == list(loaded.vocabulary.ids)
    for key in ("truth_hash", "semantic_projection_accuracy", "conventional_accuracy", "n"):
        assert loaded.scores[key] == tiny_run.scores.summary[key]
    pd.testing.assert_frame_equal(loaded.scores_frame(), tiny_run.scores.to_frame())
    per_sample = loaded.to_frame()
    assert len(per_sample) == len(loaded.predictions) and per_sample["grasp_type"].notna().all()
    test = per_sample[per_sample["split"] == "test"]
    sp_accuracy = loaded.scores["semantic_projection_accuracy"]["estimate"]
    assert test["correct"].astype(float).mean() == pytest.approx(sp_accuracy)
    assert np.allclose(test["confidence"], test[list(loaded.vocabulary.ids)].max(axis=1))


def test_load_run_of_an_unfinished_or_foreign_folder(tmp_path):
    with pytest.raises(InvalidInputError, match="no run.json"):
        sp.load_run(tmp_path)
    (tmp_path / "run.json").write_text("{}")
    with pytest.raises(InvalidInputError, match=r"did not finish .*call evaluate again"):
        sp.load_run(tmp_path)


# ---------------------------------------------------------------------------------------- compare
def test_compare_files_as_a_frame():
    a = SUBMISSIONS / "grasp-yolo" / "seed0" / "predictions.parquet"
    b = SUBMISSIONS / "uniform" / "seed0"  # a run folder: its predictions.parquet
    comparison = sp.compare_files(
        a, b, dataset="graspsynth-v1", split="seed0", size="small", config=CONFIG, names=("yolo", "uniform")
    )
    frame = comparison.to_frame()
    assert frame["metric"].tolist() == ["conventional_accuracy", "semantic_projection_accuracy"]
    assert frame["side"].tolist() == ["seen", "unseen"]
    assert np.allclose(frame["difference"], frame["a"] - frame["b"])
    assert ((frame["difference_low"] <= frame["difference"]) & (frame["difference"] <= frame["difference_high"])).all()
    assert set(frame["verdict"]) <= {"A better", "B better", "no clear difference"}
    assert comparison.summary["models"] == ["yolo", "uniform"]
