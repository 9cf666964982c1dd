"""The library API (spbench.api, re-exported from benchmark): the same numbers as the commands,
files only where asked, configs that check themselves."""

import json
import subprocess
import sys

import pytest

import spbench as sp
from spbench.cli import main
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.io import to_jsonable
from spbench.jobs.demo import make_demo
from spbench.tables.predictions import validate_output, write_predictions
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")
PROFILE = """\
name: test (declared)
source: declared
edge: {latency_ms: {mean: 12.0, std: 3.0}}
network: {latency_ms: {mean: 50.0, std: 10.0}}
cloud: {latency_ms: {mean: 60.0, std: 15.0}}
"""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A small synthetic edge/cloud pair (390 samples) with truth and a declared latency profile."""
    folder = tmp_path_factory.mktemp("api-inputs")
    data = make_demo(V1, seed=3, types_per_grasp=3, samples_per_type=10, feature_dim=4)
    ids = data.truth["sample_id"].to_numpy()
    truth = folder / "truth.csv"
    data.truth.to_csv(truth, index=False)
    edge = write_predictions(
        folder / "edge.parquet",
        validate_output(data.edge_probs, ids, n_classes=V1.n_classes, features=data.edge_features),
        V1,
    )
    cloud = write_predictions(folder / "cloud.csv", validate_output(data.cloud_probs, ids, n_classes=V1.n_classes), V1)
    profile = folder / "profile.yaml"
    profile.write_text(PROFILE)
    return {"truth": truth, "edge": edge, "cloud": cloud, "profile": profile, "folder": folder}


CONFIG = sp.ScoreConfig(calibrators=("temperature",), n_resamples=25)


def _without_files(summary: dict) -> dict:
    doc = json.loads(json.dumps(to_jsonable(summary)))
    doc.pop("files", None)
    if "hgn" in doc:
        doc["hgn"].pop("files", None)
    return doc


def test_exports_are_the_documented_api():
    assert sp.__all__[:2] == ["SCORES_SCHEMA_VERSION", "__version__"]
    for name in sp.__all__:
        assert getattr(sp, name) is not None
    assert sp.score_files is sp.api.score_files and sp.HgnConfig is sp.config.HgnConfig
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sp.nope  # noqa: B018


def test_import_benchmark_stays_light():
    code = (
        "import sys, benchmark; print(sorted(m for m in ('pandas', 'matplotlib', 'torch', 'spbench.api') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_model_process_imports_no_table_or_plotting_library():
    """Every evaluation starts a model process that imports ``spbench.run.child`` and the plugin's
    module; pandas, pyarrow, scikit-learn and matplotlib there cost each run ~0.5 s and are never used."""
    from spbench.baselines import REGISTRY

    modules = sorted({target.split(":")[0] for target in REGISTRY.values()})
    code = (
        "import importlib, sys; import spbench.run.child\n"
        f"for name in {modules!r}: importlib.import_module(name)\n"
        "print(sorted(m for m in ('pandas', 'pyarrow', 'sklearn', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert len(modules) > 5 and out.strip() == "[]"


def test_score_files_without_out_writes_nothing_and_matches_the_command(inputs, tmp_path):
    before = sorted(p.name for p in inputs["folder"].iterdir())
    result = sp.score_files(
        inputs["edge"],
        truth=inputs["truth"],
        config=CONFIG,
        cloud=inputs["cloud"],
        latency=inputs["profile"],
        hgn=sp.HgnConfig(n_resamples=25),
    )
    assert sorted(p.name for p in inputs["folder"].iterdir()) == before  # nothing written beside the inputs
    assert result.out is None and result.hgn is not None and result.hgn.files == ()
    out = tmp_path / "cli"
    assert (
        main(
            [
                "score",
                str(inputs["edge"]),
                "--truth",
                str(inputs["truth"]),
                "--calibrators",
                "temperature",
                "--bootstrap",
                "25",
                "--cloud",
                str(inputs["cloud"]),
                "--latency",
                str(inputs["profile"]),
                "--out",
                str(out),
                "--no-figures",
            ]
        )
        == 0
    )
    written = json.loads((out / "scores.json").read_text())
    assert _without_files(result.summary) == _without_files(written)
    assert written["semantic_projection_accuracy"]["estimate"] == pytest.approx(
        float((result.probs["raw"].argmax(1) == result.truth.labels)[result.truth.split == "test"].mean())
    )


def test_score_files_with_out_writes_the_outputs(inputs, tmp_path):
    out = tmp_path / "scores"
    result = sp.score_files(inputs["edge"], truth=inputs["truth"], config=CONFIG, out=out, figures=False)
    assert result.out == out and (out / "scores.json").is_file() and (out / "reliability.csv").is_file()
    assert not list(out.glob("*.png")) and result.hgn is None
    with pytest.raises(OutputExistsError):
        sp.score_files(inputs["edge"], truth=inputs["truth"], config=CONFIG, out=out, figures=False)
    # a bad input is reported before anything is written, and leaves no empty folder behind
    with pytest.raises(InvalidInputError, match=r"latency needs cloud \(the cloud model's predictions\)"):
        sp.score_files(inputs["edge"], truth=inputs["truth"], latency="paper", out=tmp_path / "never")
    assert not (tmp_path / "never").exists()


def test_analyse_hgn_is_the_analysis_score_files_runs(inputs, tmp_path):
    hgn = sp.HgnConfig(n_resamples=25, deadline_ms=120.0, penalties=(0, 1, 4, 5, 6))
    joint = sp.score_files(
        inputs["edge"], truth=inputs["truth"], config=CONFIG, cloud=inputs["cloud"], latency=inputs["profile"], hgn=hgn
    )
    edge = sp.score_files(inputs["edge"], truth=inputs["truth"], config=CONFIG)
    alone = sp.analyse_hgn(edge, inputs["cloud"], inputs["profile"], hgn)
    assert _without_files(alone.summary) == _without_files(joint.hgn.summary)
    assert alone.summary["penalties"] == [0.0, 1.0, 4.0, 5.0, 6.0] and alone.summary["deadline_ms"] == 120.0
    written = sp.analyse_hgn(edge, inputs["cloud"], inputs["profile"], hgn, out=tmp_path / "hgn", figures=False)
    assert (tmp_path / "hgn" / "routing.csv").is_file() and "routing.csv" in written.files
    assert written.routing.equals(alone.routing)


def test_configs_check_themselves():
    with pytest.raises(InvalidInputError, match="--objective"):
        sp.HgnConfig(objective="fastest")
    with pytest.raises(InvalidInputError, match="penalties"):
        sp.HgnConfig(penalties=(0, 1, 5))
    with pytest.raises(InvalidInputError, match="mix-seen-share"):
        sp.HgnConfig(mix_seen_share=1.0)
    with pytest.raises(InvalidInputError, match="bootstrap unit"):
        sp.ScoreConfig(bootstrap_unit="pixel")
    with pytest.raises(InvalidInputError, match="splits"):
        sp.RunConfig(splits=("dev",))
    assert sp.HgnConfig().budget_ms == 150.0 and sp.HgnConfig(deadline_ms=None).budget_ms == 150.0
    assert sp.HgnConfig(deadline_ms=90.0).budget_ms == 90.0
    assert sp.HgnConfig(deadline_ms=90.0, latency_budget_ms=200.0).budget_ms == 200.0
    with pytest.raises(AttributeError):
        sp.ScoreConfig().n_bins = 3  # frozen
