"""Trust (issue 11): what a hostile or careless plugin, run or user can no longer do.

One test (or a few) per failure found by probing the toolkit: the spy plugin,
the forking plugin, the sleeping fit, two runs into one folder, an edited
file in a scored folder, file modes, and tracebacks that became one-line errors.
The hostile submissions are in tests/test_submission_trust.py.
"""

from __future__ import annotations

import json
import os
import re
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spbench.cli import main
from spbench.errors import OutputExistsError, PluginTimeoutError
from spbench.io import write_json_atomic
from spbench.run import CHUNK_DIR, INPUTS_DIR, ForeignChunkError, child_environment, chunk_files, evaluate
from spbench.run.process import CHILD_MALLOC_DEFAULTS
from spbench.run.sandbox import INPUTS_MOUNT

PLUGINS = Path(__file__).parent / "plugins"
HOSTILE = PLUGINS / "hostile.py"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def reports_allowed(tmp_path, monkeypatch):
    """The spies here write what they saw into the test's folder: the sandbox shares it (recorded in
    run.json).  tests/test_hostile_plugins.py shares nothing."""
    monkeypatch.setenv("SPBENCH_SANDBOX_SHARE", str(tmp_path))


@pytest.fixture(scope="module", autouse=True)
def private_image_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path_factory.mktemp("spbench-cache")))
        yield


@pytest.fixture(scope="module")
def named_samples(tmp_path_factory) -> pd.DataFrame:
    """12 tiny PNGs whose paths name their object type, as GraspSynth's do (…/apple/gs1-apple-0001.png)."""
    from PIL import Image

    root = tmp_path_factory.mktemp("named")
    rng = np.random.default_rng(5)
    objects = ["apple", "banana", "kettle", "pen"]
    grasps = ["power_sphere", "medium_wrap", "large_diameter", "writing_tripod"]
    rows = []
    for i in range(12):
        obj = objects[i % 4]
        folder = root / obj
        folder.mkdir(exist_ok=True)
        path = folder / f"gs1-{obj}-{i:04d}.png"
        size = (10 + i % 3, 12)  # native sizes differ: no image cache for a model that takes native sizes
        Image.fromarray(rng.integers(0, 256, size=(*size, 3), dtype=np.uint8)).save(path)
        split = "train" if i < 4 else "val" if i < 8 else "test"
        rows.append(
            {
                "sample_id": f"gs1-{obj}-{i:04d}",
                "split": split,
                "image": str(path),
                "gaze_x": 0.5,
                "gaze_y": 0.5,
                "object_type": obj,
                "grasp_type": grasps[i % 4],
            }
        )
    frame = pd.DataFrame(rows)
    frame.to_csv(root / "samples.csv", index=False)
    return frame


def _run_cli(args: list[str], env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m benchmark ARGS`` in a fresh process (so the model process's parent has a real argv)."""
    full_env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "benchmark", *args],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=timeout,
        cwd=REPO,
    )


# ------------------------------------------------------------------------------------------ 1. the spy


def test_spy_plugin_finds_no_labels_argv_or_secrets(named_samples, tmp_path):
    samples_csv = Path(named_samples["image"].iloc[0]).parents[1] / "samples.csv"
    out, report = tmp_path / "run", tmp_path / "seen.json"
    result = _run_cli(
        [
            "evaluate",
            f"{HOSTILE}:SpyModel",
            "--samples",
            str(samples_csv),
            "--out",
            str(out),
            "-o",
            f"report={report}",
            "--no-score",
            "--latency-samples",
            "0",
            "--quiet",
        ],
        env={"MY_SECRET_TOKEN": "hunter2"},
    )
    assert result.returncode == 0, result.stderr
    seen = json.loads(report.read_text())
    assert seen["truth_files"] == []  # the parent's command line names --out, but no truth is there yet
    run = json.loads((out / "run.json").read_text())
    if run["sandbox"]["kind"] == "bubblewrap":  # its own pid namespace: no parent to read
        assert str(out) not in " ".join(seen["parent_cmdline"])
    else:
        assert str(out) in " ".join(seen["parent_cmdline"])  # (the spy really looked where the answers were)
    assert seen["argv"] == ["spbench-model"] or str(out) not in " ".join(seen["argv"])
    assert "MY_SECRET_TOKEN" not in seen["environ"]
    assert "PATH" in seen["environ"]
    assert set(CHILD_MALLOC_DEFAULTS) <= set(seen["environ"])  # the model process starts with them
    # the validation images fit() gets do not name their objects
    assert seen["val_paths"] and not any(
        obj in p for p in seen["val_paths"] for obj in ("apple", "banana", "kettle", "pen")
    )
    assert (out / "truth.csv").is_file()  # written after the last prediction
    assert not (out / INPUTS_DIR).exists()  # the opaque links are gone after the run
    run = json.loads((out / "run.json").read_text())
    assert run["isolation"]["argv"] == "withheld"
    assert run["isolation"]["truth"] == "written after the last prediction"


def test_model_without_image_cache_sees_no_path_that_names_an_object(named_samples, tmp_path):
    """Native-size images (no cache): the child decodes files itself. A model that digs the runner's job
    out of its caller's frames finds only opaque links."""
    out, report = tmp_path / "run", tmp_path / "frames.json"
    evaluate(
        f"{HOSTILE}:PathSpyModel",
        named_samples,
        out,
        batch_size=2,
        latency_samples=0,
        progress=False,
        image_cache=False,
        model_kwargs={"report": str(report)},
        fit=False,
    )
    found = json.loads(report.read_text())
    assert found["paths"], "the spy found the job's paths (else this test proves nothing)"
    assert all(re.search(rf"(/{INPUTS_DIR}|{INPUTS_MOUNT})/q[0-9a-f]{{16}}", p) for p in found["paths"])
    for obj in ("apple", "banana", "kettle", "pen"):
        assert not any(obj in p for p in found["paths"])
    run = json.loads((out / "run.json").read_text())
    assert run["isolation"]["image_paths"] in ("opaque links", "opaque copies")
    assert run["isolation"]["files_linked"] + run["isolation"]["files_copied"] == 8  # val + test images


def test_job_paths_are_opaque(named_samples, tmp_path, monkeypatch):
    """What the model process is sent for a run without the cache: paths under opaque names only."""
    from spbench.run.process import ModelProcess

    sent = []
    original = ModelProcess.send

    def spy(self, *task):
        sent.append(task)
        return original(self, *task)

    monkeypatch.setattr(ModelProcess, "send", spy)
    out = tmp_path / "run"
    evaluate(
        f"{PLUGINS / 'valid.py'}:ValidModel",
        named_samples,
        out,
        batch_size=4,
        latency_samples=2,
        latency_warmup=1,
        progress=False,
        image_cache=False,
    )
    texts = json.dumps([t for t in sent if t[0] in ("run", "latency")], default=str)
    assert re.search(r"q[0-9a-f]{16}", texts)
    for obj in ("apple", "banana", "kettle", "pen"):
        assert obj not in texts


# ------------------------------------------------------------------------------------------ 2. children


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def sleepers(seconds: str) -> list[int]:
    """Pids of the machine's ``sleep SECONDS`` processes (seen from here: also those in a sandbox)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit() and _alive(int(entry)):
            try:
                if Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")[:2] == [b"sleep", seconds.encode()]:
                    found.append(int(entry))
            except OSError:
                pass
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process tree via /proc: Linux only")
def test_children_of_the_model_do_not_outlive_the_run(named_samples, tmp_path):
    report, seconds = tmp_path / "pids.json", f"{600 + os.getpid() % 1000 / 1000:.3f}"
    evaluate(
        f"{HOSTILE}:ForkingModel",
        named_samples,
        tmp_path / "run",
        batch_size=4,
        latency_samples=0,
        progress=False,
        model_kwargs={"report": str(report), "seconds": seconds},
        fit=False,
    )
    pids = json.loads(report.read_text())
    assert len(pids) == 15
    deadline = time.monotonic() + 5
    while sleepers(seconds) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sleepers(seconds) == []


# ------------------------------------------------------------------------------------------ 3. time limits


def test_fit_has_a_time_limit(named_samples, tmp_path):
    start = time.monotonic()
    with pytest.raises(PluginTimeoutError, match="--fit-timeout"):
        evaluate(
            f"{HOSTILE}:SleepyFitModel",
            named_samples,
            tmp_path / "run",
            latency_samples=0,
            progress=False,
            fit_timeout=1.5,
        )
    assert time.monotonic() - start < 60


def test_load_timeout_is_an_option(tmp_path):
    result = _run_cli(["evaluate", "--help"])
    assert "--load-timeout" in result.stdout and "--fit-timeout" in result.stdout


# ------------------------------------------------------------------------------------------ network


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="network namespaces: Linux only")
def test_model_process_has_no_network(named_samples, tmp_path):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    threading.Thread(target=lambda: server.accept(), daemon=True).start()
    try:
        report = tmp_path / "net.txt"
        out = tmp_path / "run"
        evaluate(
            f"{HOSTILE}:NetworkModel",
            named_samples,
            out,
            batch_size=8,
            latency_samples=0,
            progress=False,
            fit=False,
            model_kwargs={"port": port, "report": str(report)},
        )
        network = json.loads((out / "run.json").read_text())["isolation"]["network"]
        if network.startswith("not isolated"):
            pytest.skip(f"this OS refused a network namespace: {network}")
        assert network.startswith("none")
        assert report.read_text().startswith("refused")
        # and with --allow-network the same model gets through
        evaluate(
            f"{HOSTILE}:NetworkModel",
            named_samples,
            tmp_path / "open",
            batch_size=8,
            latency_samples=0,
            progress=False,
            fit=False,
            allow_network=True,
            model_kwargs={"port": port, "report": str(report)},
        )
        assert report.read_text() == "connected"
    finally:
        server.close()


def test_child_environment_keeps_what_a_model_needs():
    env = child_environment(
        {
            "PATH": "/bin",
            "OMP_NUM_THREADS": "1",
            "AWS_SECRET_ACCESS_KEY": "x",
            "HF_HOME": "/h",
            "GITHUB_TOKEN": "t",
            "LC_ALL": "C",
        }
    )
    assert env == {"PATH": "/bin", "OMP_NUM_THREADS": "1", "HF_HOME": "/h", "LC_ALL": "C", **CHILD_MALLOC_DEFAULTS}


def test_the_users_own_malloc_settings_replace_the_defaults():
    assert child_environment({"PATH": "/bin", "MALLOC_ARENA_MAX": "2"}) == {"PATH": "/bin", "MALLOC_ARENA_MAX": "2"}
    tunables = "glibc.malloc.trim_threshold=0"
    assert child_environment({"GLIBC_TUNABLES": tunables}) == {"GLIBC_TUNABLES": tunables}


# ------------------------------------------------------------------------------------------ 4. two runs


def test_second_run_into_a_locked_folder_is_refused(named_samples, tmp_path):
    samples_csv = Path(named_samples["image"].iloc[0]).parents[1] / "samples.csv"
    out = tmp_path / "run"
    slow = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "benchmark",
            "evaluate",
            f"{HOSTILE}:SeededModel",
            "--samples",
            str(samples_csv),
            "--out",
            str(out),
            "-o",
            "load_seconds=4",
            "--no-score",
            "--latency-samples",
            "0",
            "--quiet",
        ],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "plan.json").is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "plan.json").is_file()
        with pytest.raises(OutputExistsError, match="another spbench run"):
            evaluate(
                f"{HOSTILE}:SeededModel",
                named_samples,
                out,
                model_kwargs={"seed": 1},
                latency_samples=0,
                progress=False,
            )
    finally:
        _, err = slow.communicate(timeout=120)
    assert slow.returncode == 0, err
    # A's run is intact and B, rerun later, is told the folder holds another run
    with pytest.raises(OutputExistsError, match="different settings"):
        evaluate(
            f"{HOSTILE}:SeededModel", named_samples, out, model_kwargs={"seed": 1}, latency_samples=0, progress=False
        )
    preds = pd.read_parquet(out / "predictions.parquet")
    assert preds.iloc[:, 1:14].to_numpy().argmax(axis=1).tolist() == [0] * len(preds)  # seed 0's answers


def test_resume_refuses_chunks_of_another_plan(named_samples, tmp_path):
    """The old race, replayed by hand: B's plan.json next to A's chunks. Never "resumed" as B's."""
    out = tmp_path / "run"
    evaluate(
        f"{HOSTILE}:SeededModel",
        named_samples,
        out,
        batch_size=2,
        latency_samples=0,
        progress=False,
        model_kwargs={"seed": 0},
    )
    plan = json.loads((out / "plan.json").read_text())
    (out / "predictions.parquet").unlink()
    (out / "run.json").unlink()
    write_json_atomic(out / "plan.json", {**plan, "model_kwargs": {"seed": 1}, "seed": 0})
    assert chunk_files(out)
    with pytest.raises(ForeignChunkError, match=r"another run .* than this one .*seed"):
        evaluate(
            f"{HOSTILE}:SeededModel",
            named_samples,
            out,
            batch_size=2,
            latency_samples=0,
            progress=False,
            model_kwargs={"seed": 1},
        )
    assert chunk_files(out)  # nothing was deleted: the user decides (--force)
    evaluate(
        f"{HOSTILE}:SeededModel",
        named_samples,
        out,
        batch_size=2,
        latency_samples=0,
        progress=False,
        model_kwargs={"seed": 1},
        force=True,
    )
    preds = pd.read_parquet(out / "predictions.parquet")
    assert preds.iloc[:, 1:14].to_numpy().argmax(axis=1).tolist() == [1] * len(preds)
    assert (out / CHUNK_DIR).is_dir()


# ------------------------------------------------------------------------------------------ 5. --force


@pytest.fixture()
def scored_files(tmp_path):
    from spbench.jobs.demo import make_demo
    from spbench.tables.predictions import validate_output, write_predictions
    from spbench.vocabulary import default_vocabulary

    vocab = default_vocabulary()
    demo = make_demo(vocab, seed=3, types_per_grasp=4, samples_per_type=6)
    truth_path = tmp_path / "truth.csv"
    demo.truth.to_csv(truth_path, index=False)
    preds = validate_output(demo.edge_probs, demo.truth["sample_id"], n_classes=13)
    return truth_path, write_predictions(tmp_path / "preds.parquet", preds, vocab)


def test_force_never_removes_a_file_written_during_scoring(scored_files, tmp_path, monkeypatch):
    import spbench.api as scores_module  # where score_files looks up write_score_outputs

    truth_path, pred_path = scored_files
    out = tmp_path / "scores"
    original = scores_module.write_score_outputs

    def with_user_edit(out_dir, *args, **kwargs):
        (Path(out_dir) / "notes.md").write_text("my notes, written while spbench was scoring")
        return original(out_dir, *args, **kwargs)

    monkeypatch.setattr(scores_module, "write_score_outputs", with_user_edit)
    base = ["score", str(pred_path), "--truth", str(truth_path), "--out", str(out), "--bootstrap", "10", "--no-figures"]
    assert main(base) == 0
    monkeypatch.setattr(scores_module, "write_score_outputs", original)
    files = json.loads((out / "scores.json").read_text())["files"]
    assert "notes.md" not in files
    assert files["reliability.csv"] and len(files["reliability.csv"]) == 64  # recorded with its hash
    assert main(base + ["--calibrators", "temperature", "--force"]) == 0
    assert (out / "notes.md").read_text().startswith("my notes")
    assert not (out / "calibrators" / "dirichlet.json").exists()  # an unchanged output of the old run: removed


def test_force_keeps_an_output_the_user_edited(scored_files, tmp_path, capsys):
    truth_path, pred_path = scored_files
    out = tmp_path / "scores"
    base = ["score", str(pred_path), "--truth", str(truth_path), "--out", str(out), "--bootstrap", "10", "--no-figures"]
    assert main(base) == 0
    edited = out / "calibrators" / "dirichlet.json"
    edited.write_text(edited.read_text() + " ")
    assert main(base + ["--calibrators", "temperature", "--force"]) == 0
    assert edited.is_file()
    assert "has changed since" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ 7. modes


def test_files_get_the_umask_modes(tmp_path):
    from spbench.io import make_temp_dir, write_text_atomic

    old = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
        folder = make_temp_dir(tmp_path, "t-")
        os.umask(0o077)
        private = write_text_atomic(tmp_path / "b.txt", "y")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert stat.S_IMODE(folder.stat().st_mode) == 0o755
    assert stat.S_IMODE(private.stat().st_mode) == 0o600


# ------------------------------------------------------------------------------------------ 8. errors


def test_out_under_a_file_or_unwritable_is_one_line_before_scoring(scored_files, tmp_path, capsys, monkeypatch):
    import spbench.api as api

    truth_path, pred_path = scored_files
    # patched where `spbench score` reaches it: spbench.api imports the name
    monkeypatch.setattr(api, "score", lambda *a, **k: pytest.fail("scored before checking --out"))
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    for out in (blocker / "scores", Path("/proc/spbench-cannot-write-here")):
        code = main(["score", str(pred_path), "--truth", str(truth_path), "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2
        assert len(err.strip().splitlines()) == 1 and err.startswith("error: ")
        assert "Traceback" not in err


@pytest.mark.parametrize("column, value", [("sample_id", ""), ("sample_id", "NA"), ("object_type", "")])
def test_truth_with_blank_cells_is_a_clear_error(scored_files, tmp_path, capsys, column, value):
    truth_path, pred_path = scored_files
    frame = pd.read_csv(truth_path, dtype=str)
    frame.loc[3, column] = value
    bad = tmp_path / "bad-truth.csv"
    frame.to_csv(bad, index=False)
    assert main(["score", str(pred_path), "--truth", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"column {column!r} is empty or NA" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_header_only_predictions_say_no_rows(scored_files, tmp_path, capsys):
    truth_path, pred_path = scored_files
    header = pd.read_parquet(pred_path).iloc[:0]
    empty = tmp_path / "empty.csv"
    header.to_csv(empty, index=False)
    assert main(["score", str(empty), "--truth", str(truth_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {empty}: the table has a header but no rows; expected one row per predicted sample"]


def test_non_utf8_vocabulary_is_a_clear_error(scored_files, tmp_path, capsys):
    truth_path, pred_path = scored_files
    vocab = tmp_path / "vocab.yaml"
    vocab.write_bytes(b"name: caf\xe9\n")
    assert main(["score", str(pred_path), "--truth", str(truth_path), "--vocabulary", str(vocab)]) == 2
    err = capsys.readouterr().err
    assert "not UTF-8" in err and "Traceback" not in err


def test_missing_data_extra_names_the_install_command(tmp_path):
    """GraspSynth without pybullet: one line naming `pip install 'spbench[data]'`, not a pool's traceback."""
    code = (
        "import sys, importlib.util; orig = importlib.util.find_spec;"
        "importlib.util.find_spec = lambda name, *a: None if name == 'pybullet' else orig(name, *a);"
        "sys.modules['pybullet'] = None;"  # and importing it fails as if it were not installed
        "from spbench.cli import main; sys.exit(main(['data', 'generate', '--size', 'tiny', '--out', "
        f"{str(tmp_path / 'gs')!r}]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert "pip install 'spbench[data]'" in result.stderr
    assert "Traceback" not in result.stderr


def test_non_utf8_submission_yaml_is_a_clear_error(tmp_path, capsys):
    folder = tmp_path / "subs" / "entry"
    folder.mkdir(parents=True)
    (folder / "submission.yaml").write_bytes(b"name: entr\xe9\n")
    assert main(["leaderboard", "validate", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "not UTF-8" in err and "Traceback" not in err
