"""The Ray executor (spbench.jobs.executors) against the local one, on a Ray cluster started here.

The cluster is local (``ray.init(num_cpus=2)``, no dashboard), started once for
the module and stopped at its end.  Every check compares files byte for byte
with what the local executor writes.
"""

import hashlib
import importlib.util
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from spbench.cli import main
from spbench.cli.evaluate import command_args
from spbench.errors import InvalidInputError
from spbench.jobs.executors import ExecutorSpec, import_ray, parse_executor


def _importable(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # a broken or blocked install counts as absent
        return False


HAVE_RAY = _importable("ray")
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="Ray is not installed (the extra: pip install 'spbench[ray]')")
HAVE_RENDERER = all(importlib.util.find_spec(m) is not None for m in ("pybullet", "PIL"))
needs_renderer = pytest.mark.skipif(not HAVE_RENDERER, reason="rendering GraspSynth needs the data extra")
PLUGIN = str(Path(__file__).parent / "plugins" / "valid.py") + ":ValidModel"


def test_parse_executor():
    assert parse_executor("local") == ExecutorSpec()
    assert parse_executor(None).is_local
    assert parse_executor("ray") == ExecutorSpec("ray", None)
    assert parse_executor("ray:auto") == ExecutorSpec("ray", "auto")
    assert parse_executor("ray:10.0.0.1:6379").address == "10.0.0.1:6379"
    with pytest.raises(InvalidInputError, match="expected local, ray or ray:ADDRESS"):
        parse_executor("dask")


def test_missing_extra_is_one_line_naming_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(InvalidInputError, match=r"pip install 'spbench\[ray\]'"):
        import_ray()


def test_missing_extra_on_the_command_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(["data", "generate", "--size", "tiny", "--out", str(tmp_path / "d"), "--executor", "ray"]) != 0
    err = capsys.readouterr().err
    assert "spbench[ray]" in err and "Traceback" not in err


def test_resource_note_when_a_shard_cannot_be_placed():
    from spbench.jobs.executors import resource_note

    assert resource_note({"CPU": 2.0}, cpus=1, gpus=0) is None
    assert resource_note({"CPU": 16.0, "GPU": 8.0}, cpus=4, gpus=1) is None
    assert "1 GPU(s) but the Ray cluster has 0" in resource_note({"CPU": 2.0}, cpus=1, gpus=1)
    assert "4 CPU(s)" in resource_note({"CPU": 2.0}, cpus=4, gpus=0)


def test_command_args_reproduce_the_command():
    import click

    @click.command()
    @click.argument("model")
    @click.option("--size", default="small")
    @click.option("--batch-size", type=int, default=32)
    @click.option("--quiet", is_flag=True)
    @click.option("--image-cache/--no-image-cache", default=True)
    @click.option("-o", "--option", "options", multiple=True)
    @click.option("--out")
    def cmd(**kwargs):
        ctx = click.get_current_context()
        print(json.dumps(command_args(ctx, drop=("out",))))

    from click.testing import CliRunner

    res = CliRunner().invoke(
        cmd, ["m.py:M", "--size", "tiny", "--quiet", "--no-image-cache", "-o", "a=1", "-o", "b=2", "--out", "x"]
    )
    assert json.loads(res.output) == [
        "m.py:M",
        "--size",
        "tiny",
        "--quiet",
        "--no-image-cache",
        "-o",
        "a=1",
        "-o",
        "b=2",
    ]


# --------------------------------------------------------------------------- on a Ray cluster


@pytest.fixture(scope="module")
def ray_cluster():
    if not HAVE_RAY:
        pytest.skip("Ray is not installed (the extra: pip install 'spbench[ray]')")
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _tree(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root``."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@needs_ray
def test_workers_import_this_checkout(ray_cluster):
    from spbench.jobs.executors import _options

    @ray_cluster.remote
    def where():
        import spbench

        return spbench.__file__, os.environ.get("SPBENCH_CACHE")

    import spbench

    path, cache = ray_cluster.get(where.options(**_options()).remote())
    assert Path(path).resolve() == Path(spbench.__file__).resolve()
    assert cache == os.environ["SPBENCH_CACHE"]


@needs_ray
@needs_renderer
def test_generation_on_ray_is_byte_identical(ray_cluster, tmp_path):
    common = ["data", "generate", "--size", "tiny", "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    assert main([*common, "--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0
    local, remote = _tree(tmp_path / "local"), _tree(tmp_path / "ray")
    assert len(local) > 4 * 186  # images, depth, masks, segmentations, metadata, parts
    assert local == remote
    # a rerun on Ray finds every chunk finished and keeps the files
    (tmp_path / "ray" / "metadata.parquet").unlink()
    assert main([*common, "--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0
    assert _tree(tmp_path / "ray") == local


def _evaluate(out: Path, *extra) -> None:
    assert (
        main(
            [
                "evaluate",
                PLUGIN,
                "--size",
                "tiny",
                "--out",
                str(out),
                "--no-score",
                "--quiet",
                "--latency-samples",
                "2",
                "--batch-size",
                "4",
                *extra,
            ]
        )
        == 0
    )


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "run"
    _evaluate(out)
    return out


@needs_ray
@needs_renderer
def test_evaluation_in_two_shards_on_ray_is_byte_identical(ray_cluster, local_run, tmp_path):
    out = tmp_path / "ray"
    _evaluate(out, "--executor", "ray", "--shards", "2")
    assert (out / "predictions.parquet").read_bytes() == (local_run / "predictions.parquet").read_bytes()
    assert (out / "truth.csv").read_bytes() == (local_run / "truth.csv").read_bytes()
    plans = [json.loads((out / "shards" / str(i) / "plan.json").read_text())["shard"] for i in (0, 1)]
    assert plans == [[0, 2], [1, 2]]
    run = json.loads((out / "run.json").read_text())
    assert [m["shard"] for m in run["merged_from"]] == [[0, 2], [1, 2]]
    # the same command again resumes both shards from their chunk files
    _evaluate(out, "--executor", "ray", "--shards", "2")
    again = [json.loads((out / "shards" / str(i) / "run.json").read_text()) for i in (0, 1)]
    assert all(r["chunks_computed"] == 0 and r["chunks_resumed"] > 0 for r in again)
    assert (out / "predictions.parquet").read_bytes() == (local_run / "predictions.parquet").read_bytes()
    # --force discards the shard runs, but only what spbench wrote there: a user's file stays
    (out / "shards" / "0" / "chunks" / "my-notes.txt").write_text("mine")
    (out / "shards" / "my-plan.txt").write_text("mine too")
    _evaluate(out, "--executor", "ray", "--shards", "2", "--force")
    fresh = [json.loads((out / "shards" / str(i) / "run.json").read_text()) for i in (0, 1)]
    assert all(r["chunks_resumed"] == 0 and r["chunks_computed"] > 0 for r in fresh)
    assert (out / "shards" / "0" / "chunks" / "my-notes.txt").read_text() == "mine"
    assert (out / "shards" / "my-plan.txt").read_text() == "mine too"
    assert (out / "predictions.parquet").read_bytes() == (local_run / "predictions.parquet").read_bytes()


def _command_pid(marker: str) -> int | None:
    """The pid of the `python -m spbench evaluate` process whose command line names ``marker``."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"spbench" in argv and b"evaluate" in argv and marker.encode() in argv:
            return int(entry.name)
    return None


def _parent(pid: int) -> int:
    return int((Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[1])


@needs_ray
@needs_renderer
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the worker through /proc")
def test_killed_worker_is_retried_and_the_result_is_identical(ray_cluster, local_run, tmp_path):
    from spbench.jobs.executors import evaluate_on_ray

    out = tmp_path / "ray"
    shard0 = out / "shards" / "0"
    args = [
        "evaluate",
        PLUGIN,
        "--size",
        "tiny",
        "--quiet",
        "--latency-samples",
        "2",
        "--batch-size",
        "4",
        "-o",
        "delay=0.4",
    ]  # about 15 batches of 0.4 s per shard: time to kill it half-way
    # ValidModel's delay only sleeps (its outputs do not depend on it), so the reference is the
    # module's uninterrupted local run of the same data and batches, made without the sleeps
    reference = local_run
    errors = []

    def run():
        try:
            evaluate_on_ray(ExecutorSpec("ray"), args, out, shards=2, echo=lambda _: None)
        except BaseException as err:  # noqa: BLE001 - reported by the assertion below
            errors.append(err)

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((shard0 / "chunks").glob("chunk-*.arrow")):
        time.sleep(0.05)
    command = _command_pid(str(shard0))
    assert command is not None, "shard 0 is not running"
    worker = _parent(command)
    os.kill(worker, signal.SIGKILL)  # the Ray worker running shard 0's task dies mid-task
    thread.join(300)
    assert not thread.is_alive() and not errors, errors
    assert not Path(f"/proc/{command}").exists()  # the killed worker's command went with it
    run0 = json.loads((shard0 / "run.json").read_text())
    assert run0["resumed"] and run0["chunks_resumed"] > 0  # the retried task resumed from the chunks
    assert (out / "predictions.parquet").read_bytes() == (reference / "predictions.parquet").read_bytes()


@needs_ray
@needs_renderer
def test_pipeline_on_ray_finishes_tiny(ray_cluster, tmp_path, capsys):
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
        "--executor",
        "ray",
    ]
    assert main(args) == 0
    assert "leaderboard:" in capsys.readouterr().out
    for run in ("uniform-seed0", "colour-histogram-seed0"):
        assert (out / "runs" / run / "scores" / "scores.json").is_file()
    assert (out / "hgn" / "seed0" / "scores.json").is_file()
    assert (out / "site" / "index.html").is_file()
    assert json.loads((out / "pipeline.json").read_text())["config"]["executor"] == "ray"
    # a second run finds every run and scoring done and only rebuilds the site
    assert main(args) == 0
    assert "0 runs, 0 HGN scorings" in capsys.readouterr().out
