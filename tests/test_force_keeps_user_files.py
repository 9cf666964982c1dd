"""``evaluate --force`` removes only what spbench wrote (issue 20).

A run lists the files it writes in ``OUT/.spbench-files.json`` (before it
writes them, so a run that is interrupted leaves none of its own files
unlisted); ``--force`` removes the listed files and the folders that this
empties, never a file it did not write and never through a symbolic link,
and says in one line what it kept.  A folder of an older spbench (no list):
only the well-known names are removed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.errors import PluginCrashError
from spbench.run import CHUNK_DIR, INPUTS_DIR, RUN_FILES, chunk_files, evaluate

PLUGINS = Path(__file__).parent / "plugins"
VALID = f"{PLUGINS / 'valid.py'}:ValidModel"
RAISES = f"{PLUGINS / 'broken.py'}:RaisesOnThirdBatch"
FILES_LIST = ".spbench-files.json"


@pytest.fixture(scope="module", autouse=True)
def private_image_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path_factory.mktemp("spbench-cache")))
        yield


@pytest.fixture(scope="module")
def samples(tmp_path_factory) -> pd.DataFrame:
    """10 tiny PNGs (3 train, 3 val, 4 test) and their samples.csv."""
    from PIL import Image

    root = tmp_path_factory.mktemp("samples")
    rng = np.random.default_rng(20)
    rows = []
    for i in range(10):
        path = root / f"img{i:02d}.png"
        Image.fromarray(rng.integers(0, 256, size=(10, 12, 3), dtype=np.uint8)).save(path)
        rows.append(
            {
                "sample_id": f"s{i:02d}",
                "split": "train" if i < 3 else "val" if i < 6 else "test",
                "image": str(path),
                "gaze_x": 0.5,
                "gaze_y": 0.5,
                "object_type": f"obj{i % 3}",
                "grasp_type": ["power_sphere", "medium_wrap", "writing_tripod"][i % 3],
            }
        )
    frame = pd.DataFrame(rows)
    frame.to_csv(root / "samples.csv", index=False)
    return frame


def _run(model, samples, out, **kwargs):
    return evaluate(model, samples, out, batch_size=2, latency_samples=0, progress=False, **kwargs)


def _listed(out: Path) -> list[str]:
    data = json.loads((out / FILES_LIST).read_text())
    assert data["format"] == "spbench-run-files/1"
    assert data["files"] == sorted(data["files"])
    return data["files"]


def _users_files(out: Path) -> tuple[Path, Path]:
    """What a careless user leaves in the run's own folders: notes among the chunks, an image among the inputs."""
    notes = out / CHUNK_DIR / "my-notes.txt"
    notes.write_text("my notes on this run")
    (out / INPUTS_DIR).mkdir(exist_ok=True)
    picture = out / INPUTS_DIR / "my-image.png"
    picture.write_bytes(b"not spbench's")
    return notes, picture


@pytest.mark.parametrize("image_cache", [True, False], ids=["cache-link", "opaque-links"])
def test_force_keeps_a_users_files_in_chunks_and_model_inputs(samples, tmp_path, image_cache):
    out = tmp_path / "run"
    _run(VALID, samples, out, model_kwargs={"seed": 1}, image_cache=image_cache)
    old_chunks = [f"{CHUNK_DIR}/{p.name}" for *_, p in chunk_files(out)]
    assert old_chunks and set(old_chunks) <= set(_listed(out))
    notes, picture = _users_files(out)

    result = _run(VALID, samples, out, model_kwargs={"seed": 2}, image_cache=image_cache, force=True)

    assert notes.read_text() == "my notes on this run"
    assert picture.read_bytes() == b"not spbench's"
    assert result.kept == (f"{INPUTS_DIR}/my-image.png", f"{CHUNK_DIR}/my-notes.txt")
    assert result.force_note == (
        f"kept 2 files spbench did not write: {INPUTS_DIR}/my-image.png, {CHUNK_DIR}/my-notes.txt"
    )
    assert result.chunks_resumed == 0  # the earlier run's chunks were removed, not resumed
    listed = _listed(out)
    assert f"{CHUNK_DIR}/my-notes.txt" not in listed and f"{INPUTS_DIR}/my-image.png" not in listed
    assert {"plan.json", "predictions.parquet", "run.json"} <= set(listed)
    assert {f"{CHUNK_DIR}/{p.name}" for *_, p in chunk_files(out)} <= set(listed)
    # The run's own input links are gone again; the user's image stays.
    assert sorted(p.name for p in (out / INPUTS_DIR).iterdir()) == ["my-image.png"]
    # The same predictions as a run into an empty folder.
    fresh = _run(VALID, samples, tmp_path / "fresh", model_kwargs={"seed": 2}, image_cache=image_cache)
    pd.testing.assert_frame_equal(pd.read_parquet(result.predictions), pd.read_parquet(fresh.predictions))


def test_a_resumed_run_keeps_a_users_file_in_model_inputs(samples, tmp_path):
    out = tmp_path / "run"
    _run(VALID, samples, out, image_cache=False)
    (out / "run.json").unlink()  # as if killed after the last chunk
    notes, picture = _users_files(out)
    again = _run(VALID, samples, out, image_cache=False)
    assert again.chunks_computed == 0 and again.kept == () and again.force_note is None
    assert picture.read_bytes() == b"not spbench's" and notes.is_file()


def test_force_again_gives_the_identical_result(samples, tmp_path):
    out = tmp_path / "run"
    first = _run(VALID, samples, out)
    table = pd.read_parquet(first.predictions)
    plan = (out / "plan.json").read_bytes()
    again = _run(VALID, samples, out, force=True)
    assert again.kept == () and again.force_note is None  # nothing but spbench's files: nothing to say
    assert again.chunks_resumed == 0 and again.chunks_computed == first.chunks_computed
    pd.testing.assert_frame_equal(pd.read_parquet(again.predictions), table)
    assert (out / "plan.json").read_bytes() == plan
    assert set(_listed(out)) == {
        *(n for n in RUN_FILES if (out / n).exists()),
        *(f"{CHUNK_DIR}/{p.name}" for *_, p in chunk_files(out)),
    }


def test_the_command_says_in_one_line_what_it_kept(samples, tmp_path, capsys):
    csv = Path(samples["image"].iloc[0]).parent / "samples.csv"
    out = tmp_path / "run"
    base = ["evaluate", VALID, "--samples", str(csv), "--out", str(out), "--no-score", "--batch-size", "2"]
    base += ["--latency-samples", "0", "--quiet"]
    assert main(base) == 0
    (out / CHUNK_DIR / "my-notes.txt").write_text("mine")
    capsys.readouterr()
    assert main([*base, "--force", "-o", "seed=3"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "kept" in line]
    assert lines == [f"note: kept 1 file spbench did not write: {CHUNK_DIR}/my-notes.txt"]
    assert (out / CHUNK_DIR / "my-notes.txt").read_text() == "mine"


def test_an_interrupted_run_lists_what_it_wrote(samples, tmp_path):
    """A model that raises in its third batch: the finished chunks are kept, listed, and --force removes them."""
    out = tmp_path / "run"
    with pytest.raises(PluginCrashError):
        _run(RAISES, samples, out, image_cache=False)
    written = sorted(f"{CHUNK_DIR}/{p.name}" for p in (out / CHUNK_DIR).iterdir())
    assert written and set(written) <= set(_listed(out))
    assert not (out / INPUTS_DIR).exists()  # its input links were removed when it stopped
    notes, _ = _users_files(out)
    result = _run(VALID, samples, out, force=True)
    assert not any((out / rel).exists() for rel in written)
    assert notes.is_file() and result.kept == (f"{INPUTS_DIR}/my-image.png", f"{CHUNK_DIR}/my-notes.txt")


def test_a_chunk_being_written_is_listed_before_it_exists(tmp_path):
    """kill -9 while a chunk file is open: its temporary file is already listed, so --force removes it."""
    from spbench.run import ChunkWriter
    from spbench.run.files import RunFiles, clear_run
    from spbench.tables.predictions import validate_output
    from spbench.vocabulary import default_vocabulary

    vocab = default_vocabulary()
    (tmp_path / CHUNK_DIR).mkdir()
    probs = np.random.default_rng(0).dirichlet(np.ones(13), size=4)
    writer = ChunkWriter(tmp_path, vocab)
    writer.append(0, 1, validate_output(probs, [f"x{i}" for i in range(4)], n_classes=13))
    temporary = [p for p in (tmp_path / CHUNK_DIR).iterdir()]
    assert len(temporary) == 1 and f"{CHUNK_DIR}/{temporary[0].name}" in _listed(tmp_path)
    # (the process dies here: no commit)
    cleared = clear_run(tmp_path, RunFiles(tmp_path))
    assert cleared.removed == (f"{CHUNK_DIR}/{temporary[0].name}",) and cleared.kept == ()
    assert not (tmp_path / CHUNK_DIR).exists()  # emptied by that, so removed too


def test_force_never_follows_a_symbolic_link(tmp_path):
    from spbench.run.files import RunFiles, clear_run

    out, elsewhere = tmp_path / "run", tmp_path / "elsewhere"
    (out / CHUNK_DIR).mkdir(parents=True)
    elsewhere.mkdir()
    precious = elsewhere / "chunk-00000.arrow"
    precious.write_text("a file outside the run folder")
    (elsewhere / "thesis.tex").write_text("also outside")
    files = RunFiles(out)
    files.add(["plan.json", f"{CHUNK_DIR}/chunk-00000.arrow", f"{INPUTS_DIR}/q000000.png"])
    # A listed name that is now a link: the link goes, not what it points to.
    os.symlink(elsewhere / "thesis.tex", out / "plan.json")
    # An unlisted link: kept.
    os.symlink(elsewhere / "thesis.tex", out / CHUNK_DIR / "my-link.tex")
    # A listed file under a folder that is now a link: never reached through it.
    os.symlink(elsewhere, out / INPUTS_DIR)
    (elsewhere / "q000000.png").write_text("outside too")
    cleared = clear_run(out, RunFiles(out))
    assert cleared.removed == ("plan.json",)
    assert not os.path.lexists(out / "plan.json")
    assert (out / CHUNK_DIR / "my-link.tex").is_symlink()
    assert precious.read_text() == "a file outside the run folder"
    assert (elsewhere / "thesis.tex").read_text() == "also outside"
    assert (elsewhere / "q000000.png").read_text() == "outside too"
    assert cleared.kept == (INPUTS_DIR, f"{CHUNK_DIR}/my-link.tex")


def test_a_list_naming_files_outside_the_folder_is_ignored(tmp_path):
    from spbench.run.files import RunFiles, clear_run

    out = tmp_path / "run"
    out.mkdir()
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me")
    (out / FILES_LIST).write_text(
        json.dumps({"format": "spbench-run-files/1", "files": ["../outside.txt", str(outside), "run.json"]})
    )
    (out / "run.json").write_text("{}")
    cleared = clear_run(out, RunFiles(out))
    assert cleared.removed == ("run.json",) and outside.read_text() == "keep me"


def test_a_folder_of_an_older_spbench_loses_only_the_well_known_files(samples, tmp_path):
    out = tmp_path / "run"
    _run(VALID, samples, out, model_kwargs={"seed": 1})
    (out / FILES_LIST).unlink()  # as written by a version before issue 20
    notes, picture = _users_files(out)
    (out / "notes.md").write_text("mine")
    result = _run(VALID, samples, out, model_kwargs={"seed": 2}, force=True)
    assert notes.is_file() and picture.is_file() and (out / "notes.md").read_text() == "mine"
    assert result.chunks_resumed == 0
    assert result.kept == (f"{INPUTS_DIR}/my-image.png", f"{CHUNK_DIR}/my-notes.txt", "notes.md")
    assert result.force_note is not None
    assert "no list of the files spbench wrote" in result.force_note
    assert "kept 3 files" in result.force_note and "notes.md" in result.force_note
    assert FILES_LIST in os.listdir(out)  # the run lists its files from now on


def test_a_relative_out_lists_its_files_relative_to_it(samples, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _run(VALID, samples, Path("run"), image_cache=False)
    listed = _listed(tmp_path / "run")
    assert any(n.startswith(f"{CHUNK_DIR}/chunk-") for n in listed) and not any(n.startswith("run/") for n in listed)
    (tmp_path / "run" / CHUNK_DIR / "my-notes.txt").write_text("mine")
    again = _run(VALID, samples, Path("run"), image_cache=False, force=True)
    assert again.kept == (f"{CHUNK_DIR}/my-notes.txt",) and again.chunks_resumed == 0
