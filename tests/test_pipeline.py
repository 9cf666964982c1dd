"""The main job end to end on the tiny dataset with the core-only baselines."""

import json

import pandas as pd

from spbench.cli import main


def test_pipeline_tiny_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "job"
    args = [
        "pipeline",
        "--out",
        str(out),
        "--size",
        "tiny",
        "--seeds",
        "0",
        "--models",
        "uniform,colour-histogram",
        "--edge",
        "colour-histogram",
        "--cloud",
        "uniform",
        "--bootstrap",
        "20",
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "colour-histogram" in text and "leaderboard:" in text
    # every stage left its files
    scores = json.loads((out / "runs" / "colour-histogram-seed0" / "scores" / "scores.json").read_text())
    assert scores["split"]["split_hash"]
    hgn = json.loads((out / "hgn" / "seed0" / "scores.json").read_text())
    assert "hgn" in hgn and (out / "hgn" / "seed0" / "routing.csv").is_file()
    assert (out / "submissions" / "uniform" / "submission.yaml").is_file()
    board = pd.read_csv(out / "site" / "leaderboard.csv")
    assert {"uniform", "colour-histogram"} <= set(board.astype(str).stack())
    record = json.loads((out / "pipeline.json").read_text())
    assert record["config"]["size"] == "tiny" and record["skipped"] == {}
    # a second run keeps finished steps: nothing under runs/, hgn/ or submissions/ is rewritten
    before = _snapshot(out, ("runs", "hgn", "submissions"))
    assert main(args) == 0
    assert "done earlier, kept" in capsys.readouterr().out
    after = _snapshot(out, ("runs", "hgn", "submissions"))
    assert after == before, sorted(set(after.items()) ^ set(before.items()))[:5]


def _snapshot(root, folders) -> dict:
    """relative path -> (inode, mtime in ns, size) of every file under ``folders`` of ``root``."""
    files = [p for folder in folders for p in (root / folder).rglob("*") if p.is_file()]
    assert files
    return {str(p.relative_to(root)): (p.stat().st_ino, p.stat().st_mtime_ns, p.stat().st_size) for p in files}


def test_pipeline_bad_seeds(capsys):
    assert main(["pipeline", "--seeds", "a,b"]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_suite_picks_the_models_and_the_pair(monkeypatch, tmp_path):
    """--suite paper runs the paper's models with grasp-effnet-plus + attribute-bottleneck as the HGN pair;
    explicit --models / --edge still win; the default suite is the main job's."""
    import spbench.cli.pipeline as pipeline_command
    import spbench.jobs.pipeline as pipeline_module
    from spbench.baselines import REGISTRY
    from spbench.cli import main

    seen = []

    def fake_run(config, echo=print):
        seen.append(config)
        return pipeline_module.PipelineResult(out=config.out)

    # patch where the command looks it up (it imports the name); a real run here would train the paper's models
    monkeypatch.setattr(pipeline_command, "run_pipeline", fake_run)
    assert main(["pipeline", "--out", str(tmp_path / "a"), "--suite", "paper"]) == 0
    assert (
        main(["pipeline", "--out", str(tmp_path / "b"), "--suite", "paper", "--models", "uniform", "--edge", "uniform"])
        == 0
    )
    assert main(["pipeline", "--out", str(tmp_path / "c")]) == 0
    paper, custom, default = seen
    assert (paper.suite, custom.suite, default.suite) == ("paper", None, "default")  # named in the descriptions
    assert paper.models == pipeline_module.PAPER_MODELS and (paper.edge, paper.cloud) == (
        "grasp-effnet-plus",
        "attribute-bottleneck",
    )
    assert all(m in REGISTRY for m in paper.models)  # every suite model is a bundled plugin
    assert {m.removesuffix("-plus") for m in paper.models if m.startswith("grasp-")} == {
        "grasp-yolo",
        "grasp-vit",
        "grasp-clip",
        "grasp-effnet",
    }
    assert custom.models == ("uniform",) and custom.edge == "uniform"
    assert default.models == pipeline_module.DEFAULT_MODELS and default.edge == "efficientnet-lite0-probe"


def test_publish_replaces_only_this_jobs_entries(tmp_path, capsys):
    """--publish DIR writes the job's entries into DIR (the documented way to re-make committed
    entries): an entry of the job is replaced, any other entry there is left byte for byte."""
    pub = tmp_path / "published"
    common = ["--size", "tiny", "--seeds", "0", "--edge", "colour-histogram", "--cloud", "uniform"]
    common += ["--bootstrap", "20", "--publish", str(pub)]
    assert main(["pipeline", "--out", str(tmp_path / "a"), "--models", "uniform,colour-histogram", *common]) == 0
    assert "publishing into" in capsys.readouterr().out
    for name in ("uniform", "colour-histogram"):
        meta = (pub / name / "submission.yaml").read_text()
        assert f"name: {name}" in meta and "(spbench main job)" in meta
    kept = _snapshot(pub, ("colour-histogram",))
    uniform_yaml = (pub / "uniform" / "submission.yaml").stat().st_mtime_ns

    # the same predictions again: the entry is kept as it is (its date and verification tiers stay)
    assert main(["pipeline", "--out", str(tmp_path / "b"), "--models", "uniform", *common]) == 0
    assert f"{pub / 'uniform'}: the same predictions, kept" in capsys.readouterr().out
    assert (pub / "uniform" / "submission.yaml").stat().st_mtime_ns == uniform_yaml
    # a run whose probabilities drifted far inside the reproduction tolerance (another BLAS): the same result
    run_predictions = tmp_path / "b" / "runs" / "uniform-seed0" / "predictions.parquet"
    original = run_predictions.read_bytes()
    drift = pd.read_parquet(run_predictions)
    drift[drift.columns[1]] += 1e-7
    drift.to_parquet(run_predictions)
    scores = run_predictions.parent / "scores"
    rescore = ["score", str(run_predictions), "--dataset", "graspsynth-v1", "--split", "seed0", "--size", "tiny"]
    assert main([*rescore, "--out", str(scores), "--force"]) == 0  # the run stays self-consistent
    assert run_predictions.read_bytes() != original
    assert main(["pipeline", "--out", str(tmp_path / "b"), "--models", "uniform", *common]) == 0
    assert f"{pub / 'uniform'}: the same predictions, kept" in capsys.readouterr().out
    # the same predictions but another declaration (a plugin that now declares more): replaced
    meta = pub / "uniform" / "submission.yaml"
    meta.write_text(meta.read_text().replace("(spbench main job)", "(an older job)"))
    assert main(["pipeline", "--out", str(tmp_path / "b"), "--models", "uniform", *common]) == 0
    assert f"{pub / 'uniform'}: replaced" in capsys.readouterr().out
    assert "(spbench main job)" in meta.read_text()
    uniform_yaml = meta.stat().st_mtime_ns
    frame = pd.read_parquet(pub / "uniform" / "seed0" / "predictions.parquet")
    # other predictions (a changed entry): replaced; the entry the job does not name is untouched
    frame.iloc[0:1].to_parquet(pub / "uniform" / "seed0" / "predictions.parquet")
    assert main(["pipeline", "--out", str(tmp_path / "b"), "--models", "uniform", *common]) == 0
    text = capsys.readouterr().out
    assert f"{pub / 'uniform'}: replaced" in text
    assert _snapshot(pub, ("colour-histogram",)) == kept
    assert (pub / "uniform" / "submission.yaml").stat().st_mtime_ns != uniform_yaml
    assert len(pd.read_parquet(pub / "uniform" / "seed0" / "predictions.parquet")) == len(frame)
    record = json.loads((tmp_path / "b" / "pipeline.json").read_text())
    assert record["config"]["publish"] == str(pub)


def test_suite_is_named_in_the_descriptions(tmp_path):
    from spbench.jobs.pipeline import PipelineConfig, run_pipeline

    config = PipelineConfig(
        out=tmp_path / "job",
        size="tiny",
        seeds=(0,),
        models=("uniform",),
        edge="uniform",
        cloud="uniform",
        n_resamples=20,
        suite="paper",
    )
    run_pipeline(config, echo=lambda line: None)
    meta = (tmp_path / "job" / "submissions" / "uniform" / "submission.yaml").read_text()
    assert "(spbench pipeline --suite paper)" in meta
