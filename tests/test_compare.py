"""Paired comparison of two models: same resamples, difference interval."""

import json

import numpy as np
import pytest

from spbench.cli import main
from spbench.jobs.demo import make_demo
from spbench.scoring import stats
from spbench.scoring.compare import compare
from spbench.tables.predictions import validate_output, write_predictions
from spbench.tables.truth import truth_from_frame
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


@pytest.fixture(scope="module")
def demo():
    return make_demo(V1, seed=5, types_per_grasp=4, samples_per_type=10)


def test_difference_uses_the_same_draws(demo):
    ids = demo.truth["sample_id"]
    a = validate_output(demo.edge_probs, ids, n_classes=13)
    b = validate_output(demo.cloud_probs, ids, n_classes=13)
    truth = truth_from_frame(demo.truth, V1)
    result = compare(a, b, truth, n_resamples=200, names=("edge", "cloud"))
    sp = result["semantic_projection_accuracy"]
    assert sp["difference"]["estimate"] == pytest.approx(sp["edge"]["estimate"] - sp["cloud"]["estimate"])
    # independent check: the same plan, differences of the two accuracies per resample
    m = (demo.truth["split"] == "test").to_numpy()
    y = V1.encode(demo.truth["grasp_type"])[m]
    plan = stats.make_plan(int(m.sum()), clusters=demo.truth["object_type"].to_numpy()[m], n_resamples=200, seed=0)
    ca = (demo.edge_probs[m].argmax(1) == y).astype(float)
    cb = (demo.cloud_probs[m].argmax(1) == y).astype(float)
    reps = np.array([ca[i].mean() - cb[i].mean() for i in plan.indices()])
    assert sp["difference"]["low"] == pytest.approx(np.quantile(reps, 0.025))
    assert sp["difference"]["high"] == pytest.approx(np.quantile(reps, 0.975))
    # the cloud model is far better on unseen types in the demo: the interval excludes 0
    assert sp["difference"]["high"] < 0


def test_cli(demo, tmp_path, capsys):
    ids = demo.truth["sample_id"]
    pa = write_predictions(tmp_path / "a.csv", validate_output(demo.edge_probs, ids, n_classes=13), V1)
    pb = write_predictions(tmp_path / "b.csv", validate_output(demo.cloud_probs, ids, n_classes=13), V1)
    truth = tmp_path / "truth.csv"
    demo.truth.to_csv(truth, index=False)
    out = tmp_path / "cmp.json"
    assert main(["compare", str(pa), str(pb), "--truth", str(truth), "--bootstrap", "100", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "SP (unseen)" in text and "B better" in text
    assert json.loads(out.read_text())["bootstrap"]["unit"] == "object"
    short = write_predictions(tmp_path / "c.csv", validate_output(demo.cloud_probs[:10], ids[:10], n_classes=13), V1)
    assert main(["compare", str(pa), str(short), "--truth", str(truth)]) == 2
    assert "missing predictions" in capsys.readouterr().err
