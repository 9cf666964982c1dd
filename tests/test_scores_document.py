"""The scores.json contract (spbench.scoring.document): built by scoring, read by submissions, used by the site."""

import json
from pathlib import Path

import pytest

from spbench.config import ScoreConfig
from spbench.io import to_jsonable
from spbench.jobs.demo import make_demo
from spbench.leaderboard import values as leaderboard
from spbench.scoring.document import ScoresDocument, path_resolves, read_scores, scores_problems
from spbench.scoring.score import score
from spbench.tables.predictions import validate_output
from spbench.tables.truth import truth_from_frame
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")
COMMITTED = sorted(Path(__file__).resolve().parents[1].glob("submissions/*/seed*/scores.json"))


@pytest.fixture(scope="module")
def result():
    demo = make_demo(V1, seed=3, types_per_grasp=4, samples_per_type=12)
    preds = validate_output(demo.edge_probs, demo.truth["sample_id"], n_classes=13, features=demo.edge_features)
    return score(preds, truth_from_frame(demo.truth, V1), V1, ScoreConfig(n_resamples=20))


def _get(node, path):
    for key in path:
        node = node[key]
    return node


def test_score_builds_a_valid_document(result):
    doc = result.document
    assert isinstance(doc, ScoresDocument)
    assert doc.to_dict() == result.summary
    assert doc.calibration["temperature"].sides["unseen"].expected_calibration_error_interval.n_resamples == 20
    assert doc.semantic_projection_accuracy.estimate == result.summary["semantic_projection_accuracy"]["estimate"]


def test_every_leaderboard_path_resolves_in_a_scored_document(result):
    for spec in leaderboard.METRICS:
        assert isinstance(_get(result.summary, spec.path), float), spec.key
        if spec.interval_path:
            assert set(_get(result.summary, spec.interval_path)) >= {"estimate", "low", "high"}, spec.key


def test_a_misspelt_path_does_not_resolve():
    assert path_resolves(("calibration", "raw", "sides", "unseen", "brier_score"))
    assert not path_resolves(("calibration", "raw", "sides", "unseen", "brier"))
    assert not path_resolves(("calibration", "raw", "side", "unseen", "brier_score"))
    assert not path_resolves(("semantic_projection_accuracy", "estimate", "low"))


@pytest.mark.parametrize("path", COMMITTED[:6], ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_committed_scores_round_trip_to_the_same_bytes(path):
    text = path.read_text(encoding="utf-8")
    doc, problems = read_scores(json.loads(text), str(path))
    assert problems == []
    assert json.dumps(doc.to_dict(), indent=2) + "\n" == text


def test_problems_name_the_field(result):
    data = json.loads(json.dumps(to_jsonable(result.summary)))
    data["chance"] = "x"
    data["semantic_projection_accuracy"]["estimate"] = 1.5
    data["calibration"]["raw"]["sides"]["seen"]["brier_score"] = "a"
    data["calibraton"] = {}
    del data["toolkit_version"]
    message = "\n".join(scores_problems(data, "s.json"))
    assert "s.json: field 'chance' is 'x'; expected a number" in message
    assert "field 'semantic_projection_accuracy.estimate' is 1.5; expected a number in [0, 1]" in message
    assert "field 'calibration.raw.sides.seen.brier_score' is 'a'" in message
    assert "field 'calibraton' is not a scores.json field" in message
    assert "field 'toolkit_version' is missing" in message
    assert scores_problems([], "s.json") == ["s.json: expected a JSON object (the output of `spbench score`)"]


def test_a_document_needs_a_split_hash(result):
    data = json.loads(json.dumps(to_jsonable(result.summary)))
    data["truth_hash"] = None
    assert scores_problems(data, "s.json") == ["s.json: neither 'split.split_hash' nor 'truth_hash' is recorded"]


def test_scores_say_their_format_and_a_legacy_schema_version_is_read(result):
    assert next(iter(result.summary.items())) == ("format", "spbench-scores/1")
    legacy = {"schema_version": 1, **{k: v for k, v in result.summary.items() if k != "format"}}
    doc, problems = read_scores(legacy, "old.json")
    assert problems == [] and doc.format == "spbench-scores/1" and doc.schema_version is None
    assert doc.to_dict() == result.summary  # migrated: written back as the current format, first key


def test_an_unknown_format_or_schema_version_is_refused(result):
    newer = {**result.summary, "format": "spbench-scores/9"}
    assert scores_problems(newer, "s.json") == [
        "s.json: field 'format' is 'spbench-scores/9'; this toolkit reads spbench-scores/1. "
        "Rescore with this spbench version"
    ]
    legacy = {"schema_version": 2, **{k: v for k, v in result.summary.items() if k != "format"}}
    assert "s.json: field 'schema_version' is 2; this toolkit reads format spbench-scores/1" in "\n".join(
        scores_problems(legacy, "s.json")
    )
    bare = {k: v for k, v in result.summary.items() if k != "format"}
    assert scores_problems(bare, "s.json") == ["s.json: field 'format' is missing; expected spbench-scores/1"]
