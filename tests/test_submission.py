"""Submissions: strict metadata, folder validation and the `spbench submit` round trip."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from spbench import __version__
from spbench.cli import COMMANDS, main
from spbench.cli.submit import leaderboard, submit
from spbench.data.datasets import truth_table
from spbench.errors import InvalidSubmissionError, OutputExistsError
from spbench.io import file_sha256
from spbench.submission.checks import frozen_split_hashes, load_submission, load_submissions
from spbench.submission.make import make_submission
from spbench.submission.meta import SubmissionMeta, meta_problems, meta_to_yaml
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")
MODEL = {
    "name": "toy",
    "version": "0.2.0",
    "parameters": 1234,
    "roles": ["edge"],
    "input_resolution": None,
    "uses_focus_point": True,
    "uses_depth": False,
    "latency_source": "measured",
    "vocabulary": "v1",
    "description": "a toy model",
}


def make_run(
    base: Path, name: str, seed: int, *, size: str = "tiny", strength: float = 1.5, model: dict | None = None
) -> Path:
    """A run folder like `spbench evaluate` writes: predictions, run.json, model.json, scores/."""
    truth = truth_table("graspsynth-v1", f"seed{seed}", size=size)
    rng = np.random.default_rng(seed)
    labels = V1.encode(truth["grasp_type"])
    probs = rng.dirichlet(np.ones(13), size=len(truth))
    probs[np.arange(len(truth)), labels] += rng.random(len(truth)) * strength
    probs /= probs.sum(axis=1, keepdims=True)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    run = base / f"{name}-seed{seed}"
    run.mkdir(parents=True)
    frame.to_parquet(run / "predictions.parquet", index=False)
    meta = dict(MODEL if model is None else model)
    (run / "run.json").write_text(json.dumps({"model": meta, "split_hash": None}))
    (run / "model.json").write_text(json.dumps({"metadata": meta}))
    (run / "latency.json").write_text(json.dumps({"source": "measured", "median_ms": 2.5}))
    assert (
        main(
            [
                "score",
                str(run / "predictions.parquet"),
                "--dataset",
                "graspsynth-v1",
                "--split",
                f"seed{seed}",
                "--size",
                size,
                "--out",
                str(run / "scores"),
                "--bootstrap",
                "30",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    (run / "scores" / "reliability_unseen.png").write_bytes(b"\x89PNG\r\n\x1a\n fake figure")
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    return [make_run(base, "toy", seed) for seed in (0, 1)]


@pytest.fixture
def submission(runs, tmp_path):
    return make_submission(
        runs, tmp_path / "subs", authors=["A. Researcher"], licence="MIT", url="https://example.org/toy"
    )


def write_meta(folder: Path, **changes) -> None:
    path = folder / "submission.yaml"
    data = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))


# ------------------------------------------------------------------ metadata


def valid_meta(**changes) -> dict:
    raw = {
        "format": "spbench-submission/1",
        "name": "m",
        "version": "1",
        "authors": ["A"],
        "roles": ["edge"],
        "parameters": 1,
        "uses_focus_point": True,
        "uses_depth": False,
        "latency_source": "measured",
        "licence": "MIT",
        "date": "2025-01-31",
        "toolkit_version": "0.1.0",
        "seeds": {"seed0": {"split_hash": "0" * 64}},
    }
    raw.update(changes)
    return raw


def test_valid_metadata_parses():
    meta = SubmissionMeta(**valid_meta(roles=["edge", "cloud"]))
    assert meta.model.roles == ("cloud", "edge") and meta.format == "spbench-submission/2"
    assert meta.date.isoformat() == "2025-01-31"


@pytest.mark.parametrize("typo", ["autors", "licence_", "use_depth"])
def test_typo_field_is_named(typo):
    _, problems = meta_problems(valid_meta(**{typo: "x"}), source="sub.yaml")
    assert len(problems) == 1 and f"field {typo!r}" in problems[0] and "unknown field" in problems[0]


@pytest.mark.parametrize(
    "field,value,fragment",
    [
        ("parameters", "1234", "valid integer"),  # a string is not silently coerced
        ("uses_depth", "no", "valid boolean"),
        ("roles", ["edge", "fog"], "roles.1"),
        ("url", "javascript:alert(1)", "http"),
        ("name", "<script>x</script>", "letters, digits"),
        ("format", "spbench-submission/9", "unsupported format"),
        ("seeds", {"run0": {"split_hash": "0" * 64}}, "seedN"),
        ("seeds", {"seed0": {"split_hash": "abc"}}, "SHA-256"),
        ("seeds", {"seed0": {"split_hash": "0" * 64, "custom": True}}, "seeds.seed0.custom"),
    ],
)
def test_bad_values_name_the_field(field, value, fragment):
    _, problems = meta_problems(valid_meta(**{field: value}), source="sub.yaml")
    assert problems and any(fragment in p for p in problems), problems
    assert all(p.startswith("sub.yaml: field ") for p in problems)


def valid_meta_v2(**model_changes) -> dict:
    flat = valid_meta()
    model = {k: flat.pop(k) for k in ("roles", "parameters", "uses_focus_point", "uses_depth", "latency_source")}
    model.update(model_changes)
    return {**flat, "format": "spbench-submission/2", "model": model}


def test_v1_flat_metadata_reads_as_v2_with_a_model_block():
    old, problems = meta_problems(valid_meta(backbone="timm x"), source="s")
    new, problems2 = meta_problems(valid_meta_v2(backbone="timm x"), source="s")
    assert problems == problems2 == [] and old == new
    assert new.model.backbone == "timm x" and new.model.parameters == 1 and new.vocabulary == "v1"
    text = meta_to_yaml(old)
    assert "format: spbench-submission/2\n" in text and "\nmodel:\n  parameters: 1\n" in text
    assert meta_problems(yaml.safe_load(text), source="s") == (old, [])


@pytest.mark.parametrize("typo", ["backbon", "use_depth"])
def test_typo_inside_the_model_block_is_named(typo):
    _, problems = meta_problems(valid_meta_v2(**{typo: "x"}), source="sub.yaml")
    assert len(problems) == 1 and f"field 'model.{typo}'" in problems[0] and "unknown field" in problems[0]
    assert "known fields: parameters, total_parameters" in problems[0]


def test_the_model_block_is_strict_and_states_its_inputs():
    _, problems = meta_problems(valid_meta_v2(parameters="12"), source="s")
    assert problems == ["s: field 'model.parameters': Input should be a valid integer"]
    raw = valid_meta_v2()
    del raw["model"]["uses_depth"]
    _, problems = meta_problems(raw, source="s")
    assert len(problems) == 1 and "field 'model'" in problems[0] and "must state 'uses_depth'" in problems[0]


def test_missing_required_fields_are_listed():
    raw = valid_meta()
    for key in ("licence", "authors", "toolkit_version"):
        raw.pop(key)
    _, problems = meta_problems(raw, source="s")
    assert sorted(p.split("'")[1] for p in problems) == ["authors", "licence", "toolkit_version"]


# ------------------------------------------------------------------ submit round trip


def test_round_trip_from_runs(runs, submission):
    folder = submission.path
    assert folder.name == "toy"
    meta = yaml.safe_load((folder / "submission.yaml").read_text())
    assert (
        meta["name"] == "toy"
        and meta["model"]["parameters"] == 1234
        and meta["format"] == "spbench-submission/2"
        and meta["toolkit_version"] == __version__
    )
    assert meta["description"] == "a toy model"
    frozen = frozen_split_hashes()
    for seed, run in zip(("seed0", "seed1"), runs):
        scores = json.loads((run / "scores" / "scores.json").read_text())
        assert meta["seeds"][seed]["split_hash"] == scores["split"]["split_hash"]
        assert frozen[scores["split"]["split_hash"]] == f"graspsynth-v1/tiny/{seed}"
        published = json.loads((folder / seed / "scores.json").read_text())
        assert published["predictions"] == "predictions.parquet" and "files" not in published  # no local paths
        assert {k: v for k, v in published.items() if k != "predictions"} == {
            k: v for k, v in scores.items() if k not in ("predictions", "files")
        }
        assert meta["seeds"][seed]["predictions_sha256"] == file_sha256(run / "predictions.parquet")
        for f in ("run.json", "model.json", "latency.json", "predictions.parquet"):
            assert (folder / seed / f).is_file(), f
        assert not (folder / seed / "figures").exists()  # the site draws its own figures
    again = load_submission(folder)
    assert [s.name for s in again.seeds] == ["seed0", "seed1"]
    assert again.seeds[0].records["latency.json"]["median_ms"] == 2.5


def test_submit_refuses_overwrite_without_force(runs, submission):
    with pytest.raises(OutputExistsError, match="--force"):
        make_submission(runs, submission.path.parent, authors=["B"], licence="MIT")
    again = make_submission(runs[:1], submission.path.parent, authors=["B"], licence="MIT", force=True)
    assert [s.name for s in again.seeds] == ["seed0"]
    assert not (submission.path / "seed1").exists()  # replaced, not merged


def test_force_never_replaces_a_folder_that_is_not_a_submission(runs, tmp_path):
    victim = tmp_path / "subs" / "toy"
    victim.mkdir(parents=True)
    (victim / "precious.txt").write_text("keep me")
    with pytest.raises(OutputExistsError, match="not a submission"):
        make_submission(runs, tmp_path / "subs", authors=["B"], licence="MIT", force=True)
    assert (victim / "precious.txt").read_text() == "keep me"


def test_submit_small_predictions_limit(runs, tmp_path):
    """A frozen-split entry must carry its predictions (it is re-scored): over the limit it is refused."""
    with pytest.raises(InvalidSubmissionError, match="no predictions.parquet.*re-score"):
        make_submission(runs[:1], tmp_path, authors=["B"], licence="MIT", max_predictions_mb=0)
    sub = make_submission(runs[:1], tmp_path, authors=["B"], licence="MIT")
    assert sub.seeds[0].predictions_sha256 == file_sha256(runs[0] / "predictions.parquet")
    assert sub.seeds[0].predictions_included and sub.seeds[0].rescored


def test_submit_needs_authors_and_licence(runs, tmp_path):
    with pytest.raises(InvalidSubmissionError) as err:
        make_submission(runs, tmp_path, authors=[], licence=None)
    text = str(err.value)
    assert "'authors'" in text and "--author" in text and "'licence'" in text and "--licence" in text
    assert not any(tmp_path.iterdir())


def test_submit_rejects_two_runs_of_one_seed(runs, tmp_path):
    copy = tmp_path / "again-seed0"
    shutil.copytree(runs[0], copy)
    with pytest.raises(InvalidSubmissionError, match="both seed0"):
        make_submission([runs[0], copy], tmp_path / "subs", authors=["A"], licence="MIT")


def test_submit_rejects_runs_of_different_models(runs, tmp_path):
    other = make_run(tmp_path, "other", 2, model={**MODEL, "parameters": 99})
    with pytest.raises(InvalidSubmissionError, match="'parameters'"):
        make_submission([runs[0], other], tmp_path / "subs", authors=["A"], licence="MIT")


def test_submit_a_custom_split_from_scores_only(tmp_path):
    """Demo-style input: a scores folder of a custom truth table, no run metadata."""
    from spbench.jobs.demo import make_demo
    from spbench.tables.predictions import validate_output, write_predictions

    data = make_demo(V1, seed=3)
    truth_path = tmp_path / "truth.csv"
    data.truth.to_csv(truth_path, index=False)
    preds = validate_output(data.edge_probs, data.truth["sample_id"].to_numpy(), n_classes=V1.n_classes, source="demo")
    pred_path = write_predictions(tmp_path / "p.parquet", preds, V1)
    scores = tmp_path / "mine-seed4"
    assert (
        main(
            [
                "score",
                str(pred_path),
                "--truth",
                str(truth_path),
                "--out",
                str(scores),
                "--bootstrap",
                "20",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    with pytest.raises(InvalidSubmissionError) as err:
        make_submission([scores], tmp_path / "subs", authors=["A"], licence="MIT", name="mine")
    assert "'model.parameters'" in str(err.value) and "--parameters" in str(err.value)
    overrides = {
        "version": "1",
        "parameters": 5,
        "roles": ["edge"],
        "uses_focus_point": False,
        "uses_depth": False,
        "latency_source": "jetson-orin-nx-16gb",
    }
    with pytest.raises(InvalidSubmissionError, match="pass --custom-split"):
        make_submission([scores], tmp_path / "subs", authors=["A"], licence="MIT", name="mine", overrides=overrides)
    sub = make_submission(
        [scores], tmp_path / "subs", authors=["A"], licence="MIT", name="mine", overrides=overrides, custom_split=True
    )
    assert [s.name for s in sub.seeds] == ["seed4"] and sub.seeds[0].custom_split
    assert sub.seeds[0].frozen_split is None and sub.meta.model.latency_source == "jetson-orin-nx-16gb"


@pytest.mark.slow
def test_submit_the_demo_output(tmp_path):
    demo = tmp_path / "demo-seed0"
    assert main(["demo", "--out", str(demo), "--bootstrap", "50"]) == 0
    make_submission(
        [demo / "scores"],
        tmp_path / "subs",
        authors=["A"],
        licence="MIT",
        name="demo-edge",
        overrides={
            "version": "1",
            "parameters": 0,
            "roles": ["edge"],
            "uses_focus_point": True,
            "uses_depth": False,
            "latency_source": "declared",
        },
        custom_split=True,
    )
    from spbench.leaderboard.build import build_site

    result = build_site(tmp_path / "subs", tmp_path / "site")
    assert (result.out / "submissions" / "demo-edge.html").is_file()


# ------------------------------------------------------------------ validation of edited folders


def problems_of(folder: Path) -> str:
    with pytest.raises(InvalidSubmissionError) as err:
        load_submission(folder)
    return str(err.value)


def test_typo_in_yaml_is_an_error_naming_file_and_field(submission):
    text = (submission.path / "submission.yaml").read_text().replace("licence:", "license:")
    (submission.path / "submission.yaml").write_text(text)
    message = problems_of(submission.path)
    assert "submission.yaml" in message and "'license'" in message and "unknown field" in message


def test_repeated_yaml_key_is_an_error(submission):
    path = submission.path / "submission.yaml"
    path.write_text(path.read_text() + "licence: MIT\n")
    assert "repeated key 'licence'" in problems_of(submission.path)


def set_split_hash(root: Path, seed: str, digest: str, *, custom: bool | None = None) -> None:
    scores_path = root / seed / "scores.json"
    scores = json.loads(scores_path.read_text())
    scores["split"]["split_hash"] = digest
    scores_path.write_text(json.dumps(scores))
    seeds = yaml.safe_load((root / "submission.yaml").read_text())["seeds"]
    seeds[seed]["split_hash"] = digest
    if custom is not None:
        seeds[seed]["custom_split"] = custom
    write_meta(root, seeds=seeds)


def test_unknown_split_hash_needs_custom_mark(submission):
    set_split_hash(submission.path, "seed1", "e" * 64)
    message = problems_of(submission.path)
    assert "not a frozen split" in message and "custom_split: true" in message
    set_split_hash(submission.path, "seed1", "e" * 64, custom=True)
    sub = load_submission(submission.path)
    assert sub.seeds[1].custom_split and sub.seeds[1].frozen_split is None
    set_split_hash(submission.path, "seed0", submission.seeds[0].split_hash, custom=True)
    assert "remove 'custom_split'" in problems_of(submission.path)


def test_seed_folder_must_match_its_frozen_split(submission):
    root = submission.path
    meta = yaml.safe_load((root / "submission.yaml").read_text())
    (root / "seed1").rename(root / "seed7")
    meta["seeds"]["seed7"] = meta["seeds"].pop("seed1")
    write_meta(root, seeds=meta["seeds"])
    assert "move it to seed1/" in problems_of(root)


def test_duplicate_seeds_are_an_error(submission):
    root = submission.path
    shutil.copytree(root / "seed0", root / "seed3")
    meta = yaml.safe_load((root / "submission.yaml").read_text())
    meta["seeds"]["seed3"] = meta["seeds"]["seed0"]
    write_meta(root, seeds=meta["seeds"])
    assert "scored on frozen split graspsynth-v1/tiny/seed0 but lies in folder 'seed3'" in problems_of(root)
    for seed in ("seed0", "seed1", "seed3"):  # custom splits: only the hash tells them apart
        set_split_hash(root, seed, "c" * 64 if seed != "seed1" else "d" * 64, custom=True)
    message = problems_of(root)
    assert "seed3 and seed0 were scored on the same split" in message


def test_unlisted_and_missing_seed_folders(submission):
    root = submission.path
    shutil.rmtree(root / "seed1")
    (root / "seed5").mkdir()
    message = problems_of(root)
    assert "seed5: seed folder not listed" in message and "'seeds.seed1'" in message


def test_vocabulary_mismatch(submission):
    path = submission.path / "seed0" / "scores.json"
    scores = json.loads(path.read_text())
    scores["vocabulary"]["grasp_types"] = scores["vocabulary"]["grasp_types"][::-1]
    path.write_text(json.dumps(scores))
    assert "'vocabulary.grasp_types'" in problems_of(submission.path)
    write_meta(submission.path, vocabulary="v2")
    assert "declares vocabulary 'v2'" in problems_of(submission.path)


def test_schema_and_toolkit_version_are_checked(submission):
    path = submission.path / "seed0" / "scores.json"
    scores = json.loads(path.read_text())
    scores["schema_version"] = 99
    del scores["toolkit_version"]
    path.write_text(json.dumps(scores))
    message = problems_of(submission.path)
    assert "'schema_version' is 99" in message and "'toolkit_version' is missing" in message


def test_changed_predictions_are_detected(submission):
    path = submission.path / "seed0" / "predictions.parquet"
    path.write_bytes(path.read_bytes() + b"x")
    assert "does not match 'seeds.seed0.predictions_sha256'" in problems_of(submission.path)


def test_folder_name_must_match_and_names_are_unique(submission, tmp_path):
    shutil.copytree(submission.path, submission.path.parent / "toy-copy")
    with pytest.raises(InvalidSubmissionError, match="but the folder is 'toy-copy'"):
        load_submissions(submission.path.parent)


def test_mixed_sizes_in_one_submission_are_an_error(runs, tmp_path):
    small = make_run(tmp_path, "toy", 1, size="small")
    with pytest.raises(InvalidSubmissionError, match="different datasets, sizes"):
        make_submission([runs[0], small], tmp_path / "subs", authors=["A"], licence="MIT")


# ------------------------------------------------------------------ CLI


def test_cli_submit_and_validate(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(COMMANDS, "submit", "spbench.cli.submit:submit")
    monkeypatch.setitem(COMMANDS, "leaderboard", "spbench.cli.submit:leaderboard")
    out = tmp_path / "subs"
    args = [
        "submit",
        *map(str, runs),
        "--out",
        str(out),
        "--author",
        "A",
        "--licence",
        "MIT",
        "--date",
        "2025-02-03",
        "--url",
        "https://example.org",
    ]
    assert main(args) == 0
    assert "wrote" in capsys.readouterr().out
    assert yaml.safe_load((out / "toy" / "submission.yaml").read_text())["date"].isoformat() == "2025-02-03"
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["leaderboard", "validate", str(out)]) == 0
    assert "1 submission valid" in capsys.readouterr().out
    write_meta(out / "toy", licence=None)
    assert main(["leaderboard", "validate", str(out / "toy")]) == 2
    assert "'licence'" in capsys.readouterr().err


def test_click_commands_directly(runs, tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        submit, [str(runs[0]), "--out", str(tmp_path), "--author", "A", "--licence", "MIT", "--date", "31-01-2025"]
    )
    assert result.exit_code != 0 and "YYYY-MM-DD" in str(result.exception)
    result = runner.invoke(leaderboard, ["--help"])
    assert result.exit_code == 0 and "validate" in result.output and "build" in result.output
