"""The scoring pipeline and `spbench score` end to end on small synthetic inputs."""

import json

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.config import ScoreConfig
from spbench.jobs.demo import make_demo
from spbench.scoring import metrics
from spbench.scoring.score import score
from spbench.tables.predictions import validate_output, write_predictions
from spbench.tables.truth import truth_from_frame
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


@pytest.fixture(scope="module")
def demo():
    return make_demo(V1, seed=3, types_per_grasp=4, samples_per_type=12)


def preds_of(demo, with_features=True):
    return validate_output(
        demo.edge_probs, demo.truth["sample_id"], n_classes=13, features=demo.edge_features if with_features else None
    )


def test_headline_numbers_match_direct_computation(demo):
    truth = truth_from_frame(demo.truth, V1)
    result = score(preds_of(demo), truth, V1, ScoreConfig(n_resamples=200))
    s = result.summary
    y = V1.encode(demo.truth["grasp_type"])
    for split, key in [("val", "conventional_accuracy"), ("test", "semantic_projection_accuracy")]:
        m = (demo.truth["split"] == split).to_numpy()
        direct = np.mean(demo.edge_probs[m].argmax(1) == y[m])
        assert s[key]["estimate"] == pytest.approx(direct)
        assert s[key]["low"] <= direct <= s[key]["high"]
        assert s[key]["method"] == "cluster"
        side = "seen" if split == "val" else "unseen"
        raw = s["calibration"]["raw"]["sides"][side]
        assert raw["expected_calibration_error"] == pytest.approx(
            metrics.expected_calibration_error(demo.edge_probs[m], y[m])
        )
        assert raw["negative_log_likelihood"] == pytest.approx(
            metrics.negative_log_likelihood(demo.edge_probs[m], y[m])
        )
    assert s["chance"] == pytest.approx(1 / 13)
    assert s["n"]["val"] + s["n"]["test"] == int(demo.truth["split"].isin(["val", "test"]).sum())
    assert set(s["calibration"]) == {"raw", "temperature", "dirichlet", "density_aware"}


def test_calibrators_see_only_seen_validation(demo):
    truth_frame = demo.truth.copy()
    base = score(preds_of(demo), truth_from_frame(truth_frame, V1), V1, ScoreConfig(n_resamples=20))
    # scramble the unseen test labels within each object type's grasp: the fit must not move
    test = truth_frame["split"] == "test"
    truth_frame.loc[test, "grasp_type"] = truth_frame.loc[test, "grasp_type"].map(dict(zip(V1.ids, np.roll(V1.ids, 1))))
    moved = score(preds_of(demo), truth_from_frame(truth_frame, V1), V1, ScoreConfig(n_resamples=20))
    assert (
        base.summary["calibration"]["temperature"]["params"]["temperature"]
        == moved.summary["calibration"]["temperature"]["params"]["temperature"]
    )
    np.testing.assert_array_equal(base.probs["dirichlet"], moved.probs["dirichlet"])


def test_density_aware_is_na_without_features(demo):
    truth = truth_from_frame(demo.truth, V1)
    result = score(preds_of(demo, with_features=False), truth, V1, ScoreConfig(n_resamples=20))
    entry = result.summary["calibration"]["density_aware"]
    assert entry["available"] is False and "features" in entry["reason"]
    assert "density_aware" not in result.probs


def test_sample_bootstrap_is_labelled(demo):
    truth = truth_from_frame(demo.truth, V1)
    result = score(preds_of(demo), truth, V1, ScoreConfig(n_resamples=50, bootstrap_unit="sample", calibrators=()))
    assert result.summary["bootstrap"]["method"] == "sample"
    assert result.summary["semantic_projection_accuracy"]["method"] == "sample"


@pytest.fixture
def files(tmp_path, demo):
    truth_path = tmp_path / "truth.csv"
    demo.truth.to_csv(truth_path, index=False)
    pred_path = write_predictions(tmp_path / "preds.parquet", preds_of(demo), V1)
    return truth_path, pred_path


def test_cli_writes_every_output(files, tmp_path, capsys):
    truth_path, pred_path = files
    out = tmp_path / "scores"
    code = main(["score", str(pred_path), "--truth", str(truth_path), "--out", str(out), "--bootstrap", "50"])
    assert code == 0
    summary = json.loads((out / "scores.json").read_text())
    assert (
        summary["format"] == "spbench-scores/1"
        and "schema_version" not in summary
        and summary["vocabulary"]["name"] == "v1"
    )
    for name in [
        "reliability.csv",
        "confusion_seen.csv",
        "confusion_unseen.csv",
        "reliability_seen.png",
        "reliability_unseen.svg",
        "confusion_unseen.png",
        "calibrators/temperature.json",
    ]:
        assert (out / name).is_file(), name
    table = pd.read_csv(out / "reliability.csv")
    assert set(table["calibrator"]) == {"raw", "temperature", "dirichlet", "density_aware"}
    assert "SP accuracy (unseen)" in capsys.readouterr().out
    # a second run must not overwrite silently
    assert main(["score", str(pred_path), "--truth", str(truth_path), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (
        main(
            [
                "score",
                str(pred_path),
                "--truth",
                str(truth_path),
                "--out",
                str(out),
                "--bootstrap",
                "20",
                "--force",
                "--no-figures",
            ]
        )
        == 0
    )


def test_cli_bad_predictions_one_line_per_problem(files, tmp_path, capsys):
    truth_path, pred_path = files
    frame = pd.read_parquet(pred_path).drop(columns=["features"])
    frame.loc[0, "tripod"] = np.nan
    frame = frame.iloc[:-3]
    bad = tmp_path / "bad.csv"
    frame.to_csv(bad, index=False)
    out = tmp_path / "never"
    code = main(["score", str(bad), "--truth", str(truth_path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert err.count("error:") == 1 and "contain NaN" in err
    assert not out.exists()  # nothing written on bad input


def test_cli_missing_samples(files, tmp_path, capsys):
    truth_path, pred_path = files
    frame = pd.read_parquet(pred_path).drop(columns=["features"]).iloc[5:]
    short = tmp_path / "short.csv"
    frame.to_csv(short, index=False)
    assert main(["score", str(short), "--truth", str(truth_path), "--out", str(tmp_path / "o")]) == 2
    assert "missing predictions for samples" in capsys.readouterr().err


def test_cli_needs_truth(files, capsys):
    _, pred_path = files
    assert main(["score", str(pred_path)]) == 2
    assert "--truth" in capsys.readouterr().err


def test_cli_dataset_route_carries_split_hash(tmp_path):
    from spbench.data.datasets import load_split_truth

    loaded = load_split_truth("graspsynth-v1", "seed1", size="tiny")
    truth = loaded.samples
    rng = np.random.default_rng(0)
    frame = pd.DataFrame(rng.dirichlet(np.ones(13), size=len(truth)), columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    path = tmp_path / "p.csv"
    frame.to_csv(path, index=False)
    out = tmp_path / "s"
    assert (
        main(
            [
                "score",
                str(path),
                "--dataset",
                "graspsynth-v1",
                "--split",
                "seed1",
                "--size",
                "tiny",
                "--out",
                str(out),
                "--bootstrap",
                "20",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    summary = json.loads((out / "scores.json").read_text())
    assert summary["split"]["split_hash"] == loaded.provenance.hash
    assert summary["split"]["dataset_version"] == loaded.provenance.dataset_version


def _cloud_file(tmp_path, demo, drop=0, latency=True):
    ids = demo.truth["sample_id"].to_numpy()
    n = len(ids) - drop
    cloud = validate_output(
        demo.cloud_probs[:n], ids[:n], n_classes=13, latency_ms=np.full(n, 180.0) if latency else None
    )
    return write_predictions(tmp_path / "cloud.csv", cloud, V1)


def test_cli_cloud_adds_routing_outputs(files, tmp_path, demo):
    truth_path, pred_path = files
    out = tmp_path / "hgn"
    profile = tmp_path.parent / "profile.yaml"
    profile.write_text(
        "name: t\nsource: declared\nedge: {latency_ms: 10}\nnetwork: {latency_ms: 50}\ncloud: {latency_ms: 100}\n"
    )
    code = main(
        [
            "score",
            str(pred_path),
            "--truth",
            str(truth_path),
            "--cloud",
            str(_cloud_file(tmp_path, demo)),
            "--latency",
            str(profile),
            "--out",
            str(out),
            "--bootstrap",
            "30",
            "--no-figures",
            "--calibrators",
            "temperature",
        ]
    )
    assert code == 0
    summary = json.loads((out / "scores.json").read_text())
    assert "hgn" in summary
    for name in ["routing.csv", "uui.csv", "pareto.csv", "mix.json", "report.md"]:
        assert (out / name).is_file(), name
    md = (out / "report.md").read_text()
    assert md.startswith("# HGN") and "## The data" in md and "- chance (1/K): 7.7 %" in md
    assert "label noise (off majority)" in md and "no gaze" not in md
    routing = pd.read_csv(out / "routing.csv")
    # θ = 0 keeps every sample with positive confidence: edge-only latency of the declared profile
    first = routing[(routing["threshold"] == 0.0)].iloc[0]
    assert first["mean_latency_ms"] == pytest.approx(10.0)


def test_cli_cloud_bad_inputs(files, tmp_path, demo, capsys):
    truth_path, pred_path = files
    short = _cloud_file(tmp_path, demo, drop=len(demo.truth) // 2)
    code = main(
        [
            "score",
            str(pred_path),
            "--truth",
            str(truth_path),
            "--cloud",
            str(short),
            "--out",
            str(tmp_path / "x"),
            "--no-figures",
            "--calibrators",
            "none",
        ]
    )
    assert code == 2 and "cloud predictions lack samples" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["score", str(pred_path), "--truth", str(truth_path), "--latency", "p.yaml"]) == 2
    assert "--latency needs --cloud" in capsys.readouterr().err
    no_latency = _cloud_file(tmp_path, demo, latency=False)
    code = main(
        [
            "score",
            str(pred_path),
            "--truth",
            str(truth_path),
            "--cloud",
            str(no_latency),
            "--out",
            str(tmp_path / "y"),
            "--no-figures",
            "--calibrators",
            "none",
        ]
    )
    assert code == 2 and "needs latencies" in capsys.readouterr().err


def test_exact_edges_survive_the_file_path(tmp_path):
    """Confidences written as 0.3 / 0.6 / 0.7 / 0.8 in a CSV land in the bins and
    routing decisions of those exact values after reading (stored float32)."""
    from spbench.hgn.routing import sweep
    from spbench.tables.predictions import read_predictions

    conf = np.array([0.3, 0.6, 0.7, 0.8])
    probs = np.repeat(((1 - conf) / 12)[:, None], 13, axis=1)
    probs[:, 0] = conf
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", ["a", "b", "c", "d"])
    path = tmp_path / "p.csv"
    frame.to_csv(path, index=False)
    preds = read_predictions(path, V1)
    labels = np.zeros(4, dtype=int)
    table = metrics.reliability(preds.probs, labels, n_bins=10)
    assert table.count.tolist() == [0, 0, 1, 0, 0, 1, 1, 1, 0, 0]
    rows = sweep(preds.probs, np.zeros(4, dtype=int), labels, thresholds=[0.3, 0.8])
    # keep on edge iff conf > θ: at θ = 0.8 every sample is offloaded, at 0.3 one is
    assert rows["offload_rate"].tolist() == [0.25, 1.0]
    truth = truth_from_frame(
        pd.DataFrame(
            {
                "sample_id": list("abcd"),
                "split": ["val", "val", "test", "test"],
                "object_type": list("wxyz"),
                "grasp_type": ["large_diameter"] * 4,
            }
        ),
        V1,
    )
    result = score(preds, truth, V1, ScoreConfig(n_resamples=10, calibrators=()))
    seen = result.reliability[("raw", "val")]
    assert seen.count.tolist() == [0, 0, 1, 0, 0, 1, 0, 0, 0, 0]


def test_force_removes_outputs_the_new_run_does_not_write(files, tmp_path, demo):
    truth_path, pred_path = files
    out = tmp_path / "again"
    cloud = _cloud_file(tmp_path, demo)
    assert (
        main(
            [
                "score",
                str(pred_path),
                "--truth",
                str(truth_path),
                "--cloud",
                str(cloud),
                "--latency",
                "paper",
                "--out",
                str(out),
                "--bootstrap",
                "10",
                "--no-figures",
            ]
        )
        == 0
    )
    assert (out / "routing.csv").is_file() and (out / "calibrators" / "dirichlet.json").is_file()
    (out / "my_notes.txt").write_text("not spbench's")
    assert (
        main(
            [
                "score",
                str(pred_path),
                "--truth",
                str(truth_path),
                "--out",
                str(out),
                "--bootstrap",
                "10",
                "--no-figures",
                "--calibrators",
                "temperature",
                "--force",
            ]
        )
        == 0
    )
    summary = json.loads((out / "scores.json").read_text())
    assert "hgn" not in summary
    assert not (out / "routing.csv").exists() and not (out / "calibrators" / "dirichlet.json").exists()
    assert (out / "calibrators" / "temperature.json").is_file()
    assert (out / "my_notes.txt").read_text() == "not spbench's"  # never recorded, never removed
    assert set(summary["files"]) == {
        str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != "my_notes.txt"
    }


def test_cli_cloud_extra_ids_and_bad_options(files, tmp_path, demo, capsys):
    truth_path, pred_path = files
    ids = demo.truth["sample_id"].to_numpy()
    extra = validate_output(
        np.vstack([demo.cloud_probs, demo.cloud_probs[:1]]),
        [*ids, "stranger-0001"],
        n_classes=13,
        latency_ms=np.full(len(ids) + 1, 100.0),
    )
    extra_path = write_predictions(tmp_path / "cloud_extra.csv", extra, V1)
    base = [
        "score",
        str(pred_path),
        "--truth",
        str(truth_path),
        "--latency",
        "paper",
        "--no-figures",
        "--calibrators",
        "none",
        "--out",
        str(tmp_path / "never"),
    ]
    assert main(base + ["--cloud", str(extra_path)]) == 2
    assert "'stranger-0001'" in capsys.readouterr().err
    cloud = str(_cloud_file(tmp_path, demo))
    for option, needle in [
        (["--penalties", "0,1,5"], "five numbers"),
        (["--deadline", "-5"], "--deadline"),
        (["--mix-seen-share", "1.5"], "--mix-seen-share"),
    ]:
        assert main(base + ["--cloud", cloud, *option]) == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "never").exists()


def test_cli_measured_latency_from_run_folders(tmp_path, demo):
    """Run folders of `spbench evaluate` carry latency.json; --latency measured uses them."""
    import json as _json

    ids = demo.truth["sample_id"].to_numpy()
    runs = {}
    for name, probs, ms in [("edge", demo.edge_probs, 10.0), ("cloud", demo.cloud_probs, 90.0)]:
        run = tmp_path / name
        preds = validate_output(probs, ids, n_classes=13)
        write_predictions(run / "predictions.parquet", preds, V1)
        (run / "latency.json").write_text(_json.dumps({"raw_ms": [ms] * 20, "median_ms": ms}))
        runs[name] = run / "predictions.parquet"
    truth_path = tmp_path / "truth.csv"
    demo.truth.to_csv(truth_path, index=False)
    out = tmp_path / "scores"
    assert (
        main(
            [
                "score",
                str(runs["edge"]),
                "--truth",
                str(truth_path),
                "--cloud",
                str(runs["cloud"]),
                "--latency",
                "measured",
                "--network-ms",
                "40",
                "--out",
                str(out),
                "--no-figures",
                "--calibrators",
                "none",
                "--bootstrap",
                "10",
                "--objective",
                "max_accuracy",
            ]
        )
        == 0
    )
    routing = pd.read_csv(out / "routing.csv")
    edge_only = routing[routing["threshold"] == 0.0].iloc[0]["mean_latency_ms"]
    cloud_only = routing[routing["threshold"] == 1.0].iloc[0]["mean_latency_ms"]
    assert edge_only == pytest.approx(10.0, rel=1e-6)
    assert cloud_only == pytest.approx(10.0 + 40.0 + 90.0, rel=1e-6)


def _small_truth(**extra):
    """Hand-worked case: train 6 samples (tripod ×4, tip_pinch ×2), val 4, test 4.

    Type 'a' (train 3 tripod + 1 tip_pinch, val 1 tripod + 1 tip_pinch): majority tripod, 2 of 6 off.
    Type 'b' (train 1 tripod + 1 tip_pinch, val 2 tip_pinch): 3 tip_pinch → majority tip_pinch, 1 off.
    Type 'c' (test: tip_pinch ×3, tripod ×1): majority tip_pinch, 1 off; type 'd' test: none.
    """
    rows = [
        ("t0", "train", "a", "tripod"),
        ("t1", "train", "a", "tripod"),
        ("t2", "train", "a", "tripod"),
        ("t3", "train", "a", "tip_pinch"),
        ("t4", "train", "b", "tripod"),
        ("t5", "train", "b", "tip_pinch"),
        ("v0", "val", "a", "tripod"),
        ("v1", "val", "a", "tip_pinch"),
        ("v2", "val", "b", "tip_pinch"),
        ("v3", "val", "b", "tip_pinch"),
        ("x0", "test", "c", "tip_pinch"),
        ("x1", "test", "c", "tip_pinch"),
        ("x2", "test", "c", "tripod"),
        ("x3", "test", "c", "tip_pinch"),
    ]
    frame = pd.DataFrame(rows, columns=["sample_id", "split", "object_type", "grasp_type"])
    return frame.assign(**extra)


def test_chance_lines_and_label_noise_hand_worked():
    # Friction 6 (issue 9): uniform scored 0.274 against a printed chance of 0.200 (its accuracy
    # is the first class's share); the train-majority line now sits beside 1/K.
    from spbench.scoring.report import summary_text

    frame = _small_truth()
    truth = truth_from_frame(frame, V1)
    ids = frame["sample_id"][frame["split"] != "train"]
    uniform = validate_output(np.full((len(ids), 13), 1 / 13), ids, n_classes=13)
    s = score(uniform, truth, V1, ScoreConfig(n_resamples=20, calibrators=())).summary
    majority = s["chance_lines"]["majority_class"]
    assert s["chance_lines"]["uniform"] == pytest.approx(1 / 13)
    assert majority["grasp_type"] == "tripod" and majority["train_share"] == pytest.approx(4 / 6)
    assert majority["accuracy"] == {"seen": pytest.approx(1 / 4), "unseen": pytest.approx(1 / 4)}
    # a: off = t3, v1 (2); b: off = t4 (1); c: off = x2 (1)
    assert s["label_noise"]["train"] == {"n": 6, "off_majority": pytest.approx(2 / 6), "ceiling": pytest.approx(4 / 6)}
    assert s["label_noise"]["val"]["off_majority"] == pytest.approx(1 / 4)
    assert s["label_noise"]["test"]["off_majority"] == pytest.approx(1 / 4)
    # the uniform model answers class 0 of v1 (large_diameter, absent here): accuracy 0
    assert s["semantic_projection_accuracy"]["estimate"] == 0.0
    text = summary_text(s)
    assert "chance (1/K):                 0.077" in text
    assert "chance (train majority):      seen 0.250, unseen 0.250 (always tripod, 0.667 of train)" in text
    assert "label noise (off majority):   train 0.333 (ceiling 0.667), val 0.250 (ceiling 0.750)" in text
    assert s["focus"] == "gaze" and "no gaze" not in text
    from spbench.scoring.report import chance_and_noise_lines

    assert chance_and_noise_lines(s, percent=True) == [  # report.md's unit
        "chance (train majority):      seen 25.0 %, unseen 25.0 % (always tripod, 66.7 % of train)",
        "label noise (off majority):   train 33.3 % (ceiling 66.7 %), val 25.0 % (ceiling 75.0 %), "
        "test 25.0 % (ceiling 75.0 %)",
    ]


def test_bootstrap_resamples_groups_where_given():
    frame = _small_truth(group=["g1"] * 10 + ["g2"] * 4, focus="none")
    truth = truth_from_frame(frame, V1)
    ids = frame["sample_id"][frame["split"] != "train"]
    probs = np.eye(13)[V1.encode(frame["grasp_type"][frame["split"] != "train"])]
    probs[0] = np.eye(13)[0]  # v0 (type a) wrong: val accuracy a 1/2, b 2/2
    s = score(validate_output(probs, ids, n_classes=13), truth, V1, ScoreConfig(n_resamples=50, calibrators=())).summary
    assert s["bootstrap"]["clusters"] == "group" and s["focus"] == "none"
    # val holds one group: every resample draws it, so the interval is a point
    acc = s["conventional_accuracy"]
    assert acc["low"] == acc["high"] == acc["estimate"] == 0.75
    by_type = score(
        validate_output(probs, ids, n_classes=13),
        truth_from_frame(frame.drop(columns="group"), V1),
        V1,
        ScoreConfig(n_resamples=50, calibrators=()),
    ).summary
    assert by_type["bootstrap"]["clusters"] == "object_type"
    # resampling the two val object types separates them: a,a gives 0.5 and b,b gives 1.0
    assert by_type["conventional_accuracy"]["low"] < 0.75 < by_type["conventional_accuracy"]["high"]
