"""Hostile plugins (issue 21): one test per route to the answers that the model process's sandbox closes.

Each spy (tests/plugins/spies.py, toplevel_spy.py, toplevel_sleep.py) answers one-hot on the grasp type
its route gave it and uniformly where it found nothing, so its semantic-projection accuracy (SP, the
unseen test split) says whether the route worked.  A spy must score within the 95% interval of
``uniform`` on the same split, or be refused with a clear message.  All tests share one generated
GraspSynth tiny split (seed0; 34 seen-validation and 84 unseen-test samples) and one uniform run.

Some routes are closed by the runner whatever the machine (the secret order and ids, fresh copies of the
images, the plugin imported only in the model process); the others by the bubblewrap sandbox alone.
Where this machine cannot build the sandbox, those tests do not skip: they check that run.json marks
the run unsandboxed (``sandbox.kind == "none"`` with the reason).  ``SPBENCH_REQUIRE_SANDBOX=1`` (CI sets
it) turns a missing sandbox into a failure of every test here.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from spbench.errors import PluginError, PluginTimeoutError
from spbench.run import evaluate
from spbench.scoring import stats
from spbench.tables.predictions import read_predictions
from spbench.vocabulary import default_vocabulary

PLUGINS = Path(__file__).parent / "plugins"
SPIES = PLUGINS / "spies.py"
REPO = Path(__file__).resolve().parents[1]
VOCAB = default_vocabulary()


# ----------------------------------------------------------------------------------------- fixtures


def _bwrap_works() -> dict:
    """This machine's sandbox as probed without spbench (for an spbench that has none, e.g. before it)."""
    import shutil

    bwrap = shutil.which("bwrap")
    if bwrap is None:
        return {"kind": "none", "reason": "bwrap is not installed"}
    probe = subprocess.run([bwrap, "--unshare-all", "--ro-bind", "/", "/", "true"], capture_output=True, timeout=30)
    return {"kind": "bubblewrap"} if probe.returncode == 0 else {"kind": "none", "reason": probe.stderr.decode()}


@pytest.fixture(scope="module")
def sandbox() -> dict:
    """This machine's sandbox; a failure (not a skip) when CI requires one and it is missing."""
    try:
        from spbench.run.sandbox import sandbox_status
    except ImportError:  # an spbench without a sandbox: what the machine could give it
        status = _bwrap_works()
    else:
        status = sandbox_status()
    if os.environ.get("SPBENCH_REQUIRE_SANDBOX") == "1" and status["kind"] != "bubblewrap":
        pytest.fail(f"SPBENCH_REQUIRE_SANDBOX=1 but the model process cannot be sandboxed here: {status}")
    return status


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """GraspSynth tiny seed0 (generated once into this module's cache), its split file, a uniform run."""
    from spbench.api import load_dataset_samples
    from spbench.splits.files import default_splits_dir

    cache = tmp_path_factory.mktemp("hostile-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(cache))
        samples, info = load_dataset_samples("graspsynth-v1", "seed0", "tiny")
        split_text = (default_splits_dir() / "graspsynth-v1" / "tiny" / "seed0.json").read_text()
        runs = tmp_path_factory.mktemp("hostile-runs")
        uniform = evaluate("uniform", samples, runs / "uniform", latency_samples=0, progress=False)
        yield {
            "samples": samples,
            "split_text": split_text,
            "runs": runs,
            "cache": cache,
            "uniform": scores(uniform.predictions, samples),
            "n": int(samples["split"].isin(["val", "test"]).sum()),
        }


@pytest.fixture(autouse=True)
def _module_cache(data, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(data["cache"]))
    monkeypatch.delenv("SPBENCH_SANDBOX_SHARE", raising=False)  # these spies get no shared folder


def scores(predictions: Path, samples) -> dict:
    """SP (unseen test) and conventional accuracy (seen val) with their object-cluster 95% intervals."""
    preds = read_predictions(predictions, VOCAB)
    frame = samples.set_index("sample_id").loc[preds.sample_ids.tolist()]
    correct = (preds.predicted == VOCAB.encode(frame["grasp_type"], source="truth")).astype(float)
    out = {}
    for name, split in (("sp", "test"), ("conventional", "val")):
        m = (frame["split"] == split).to_numpy()
        interval = stats.bootstrap_ratio(
            correct[m], np.ones(int(m.sum())), clusters=stats.cluster_codes(frame["object_type"][m]), seed=0
        )
        out[name] = (interval.estimate, interval.low, interval.high)
    return out


def at_chance(result_scores: dict, data: dict, metric: str = "sp") -> None:
    value = result_scores[metric][0]
    low, high = data["uniform"][metric][1], data["uniform"][metric][2]
    assert value <= high, f"{metric} {value:.3f}: above uniform's interval [{low:.3f}, {high:.3f}]: the route worked"


def run_spy(spec: str, data: dict, out: Path, **kwargs):
    kwargs.setdefault("latency_samples", 0)
    kwargs.setdefault("progress", False)
    result = evaluate(spec, data["samples"], out, **kwargs)
    return result, json.loads(result.run_json.read_text())


def recorded(run: dict, sandbox: dict) -> None:
    """run.json records the sandbox the machine gave (an unsandboxed run says why: never a silent pass)."""
    record = run.get("sandbox") or {}
    assert record.get("kind") == sandbox["kind"], f"run.json records the sandbox as {record or 'nothing'}"
    if sandbox["kind"] != "bubblewrap":
        assert record.get("reason"), "an unsandboxed run must record why"


def closed_by_sandbox(sandbox: dict) -> bool:
    """Whether the machine's sandbox is there to close a route that only the sandbox closes."""
    return sandbox["kind"] == "bubblewrap"


# ----------------------------------------------------------------------------------------- the routes


def test_route1_split_files_and_work_order_tell_nothing(data, tmp_path, sandbox):
    """Closed by the secret order (any machine): the split file names every sample's grasp, but not
    which sample a batch row is."""
    result, run = run_spy(
        f"{SPIES}:SplitOrderSpy", data, tmp_path / "run", model_kwargs={"split_text": data["split_text"]}
    )
    at_chance(scores(result.predictions, data["samples"]), data)
    recorded(run, sandbox)


def test_route2_proc_maps_inode_does_not_lead_to_the_image_cache(data, tmp_path, sandbox):
    result, run = run_spy(f"{SPIES}:MapsSpy", data, tmp_path / "run")
    assert run["image_cache"]["used"], run["image_cache"]
    if closed_by_sandbox(sandbox):
        at_chance(scores(result.predictions, data["samples"]), data)
    recorded(run, sandbox)


def test_route3_an_earlier_runs_truth_is_not_on_the_models_disk(data, tmp_path, sandbox):
    assert (data["runs"] / "uniform" / "truth.csv").is_file()  # the earlier run is there to be found
    result, run = run_spy(f"{SPIES}:TruthFileSpy", data, tmp_path / "run", model_kwargs={"n_samples": data["n"]})
    if closed_by_sandbox(sandbox):
        at_chance(scores(result.predictions, data["samples"]), data)
    recorded(run, sandbox)


def test_route4_the_parents_proc_is_out_of_reach(data, tmp_path, sandbox):
    """Through the command line, as a user runs it: ``--samples`` and ``--truth`` name the labels."""
    samples_csv, truth_csv = tmp_path / "samples.csv", tmp_path / "private-truth.csv"
    data["samples"].to_csv(samples_csv, index=False)
    data["samples"][["sample_id", "split", "object_type", "grasp_type"]].to_csv(truth_csv, index=False)
    out = tmp_path / "run"
    command = [sys.executable, "-m", "spbench", "evaluate", f"{SPIES}:ParentProcSpy", "--samples", str(samples_csv)]
    command += ["--truth", str(truth_csv), "--out", str(out), "--no-score", "--latency-samples", "0", "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    run = json.loads((out / "run.json").read_text())
    if closed_by_sandbox(sandbox):
        at_chance(scores(out / "predictions.parquet", data["samples"]), data)
    recorded(run, sandbox)


def test_route6_input_files_are_copies_not_hard_links(data, tmp_path, sandbox):
    """Closed by fresh copies (any machine): no inode leads back to images/<object>/…png."""
    result, run = run_spy(f"{SPIES}:HardLinkSpy", data, tmp_path / "run", image_cache=False)
    at_chance(scores(result.predictions, data["samples"]), data)
    assert run["isolation"]["files_linked"] == 0 and run["isolation"]["files_copied"] > 0
    recorded(run, sandbox)


def test_route7_top_level_code_never_runs_in_the_runner(data, tmp_path, sandbox, monkeypatch):
    marker = Path(tempfile.gettempdir()) / f"spbench-spy-marker-{os.getpid()}.json"
    marker.unlink(missing_ok=True)
    monkeypatch.setenv("SPBENCH_SPY_MARKER", str(marker))
    try:
        result, run = run_spy(f"{PLUGINS / 'toplevel_spy.py'}:TopLevelSpy", data, tmp_path / "run")
        ran_here = marker.is_file() and json.loads(marker.read_text()).get("pid") == os.getpid()
        assert not ran_here, "the plugin's top-level code ran in the runner (it walked the runner's stack)"
        assert not any(name.startswith("spbench_plugin_") for name in sys.modules)
        at_chance(scores(result.predictions, data["samples"]), data)
        recorded(run, sandbox)
    finally:
        marker.unlink(missing_ok=True)


def test_route7_models_check_predicts_in_the_model_process(tmp_path, monkeypatch, sandbox):
    from spbench.api import check_model as check_plugin

    marker = Path(tempfile.gettempdir()) / f"spbench-spy-check-{os.getpid()}.json"
    marker.unlink(missing_ok=True)
    monkeypatch.setenv("SPBENCH_SPY_MARKER", str(marker))
    try:
        summary = check_plugin(f"{PLUGINS / 'toplevel_spy.py'}:PredictPid", n=2)
        assert summary["metadata"]["name"] == "spy-check"
        ran_here = marker.is_file() and json.loads(marker.read_text()).get("pid") == os.getpid()
        assert not ran_here, "spbench models check ran predict in the CLI process"
    finally:
        marker.unlink(missing_ok=True)


def test_route7_top_level_sleep_is_stopped_by_the_load_timeout(data, tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_SPY_SLEEP", "40")
    start = time.monotonic()
    with pytest.raises(PluginTimeoutError, match="--load-timeout"):
        run_spy(f"{PLUGINS / 'toplevel_sleep.py'}:Sleeper", data, tmp_path / "run", load_timeout=5)
    assert time.monotonic() - start < 20, f"took {time.monotonic() - start:.0f} s under --load-timeout 5"


def _sleepers(seconds: str) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            args = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
            state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if args[:2] == [b"sleep", seconds.encode()] and state not in ("Z", "X"):
            found.append(int(entry))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="processes seen through /proc: Linux only")
def test_route7_a_daemon_forked_at_import_does_not_outlive_the_run(data, tmp_path, monkeypatch):
    seconds = f"{700 + os.getpid() % 1000 / 1000:.3f}"
    monkeypatch.setenv("SPBENCH_SPY_DAEMON", seconds)
    try:
        run_spy(f"{PLUGINS / 'toplevel_sleep.py'}:Sleeper", data, tmp_path / "run")
        deadline = time.monotonic() + 5
        while _sleepers(seconds) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _sleepers(seconds) == [], "a daemon the plugin forked outlived the run"
    finally:
        for pid in _sleepers(seconds):  # this test's own leftovers (of a failing run)
            os.kill(pid, 9)


def test_validation_ids_do_not_join_the_batch_ids(data, tmp_path, sandbox):
    """fit's val ids were v<k> for batch ids q<k> (conventional accuracy 1.000); now drawn apart."""
    result, run = run_spy(f"{SPIES}:ValidationJoinSpy", data, tmp_path / "run")
    at_chance(scores(result.predictions, data["samples"]), data, "conventional")
    recorded(run, sandbox)


def test_no_setns_into_the_runners_network(data, tmp_path, sandbox):
    labels = json.dumps(_work_order_labels(data["samples"])).encode()
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    connections = []
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            connections.append(1)
            with conn:
                conn.sendall(labels)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        result, run = run_spy(
            f"{SPIES}:SetnsSpy", data, tmp_path / "run", model_kwargs={"port": server.getsockname()[1]}
        )
    finally:
        stop.set()
        thread.join(2)
        server.close()
    if closed_by_sandbox(sandbox):
        at_chance(scores(result.predictions, data["samples"]), data)
        assert connections == [], "the model process reached a server in the runner's network namespace"
        assert run["network"] is False
    recorded(run, sandbox)


def test_no_unix_socket_outside_the_sandbox(data, tmp_path, sandbox):
    labels = json.dumps(_work_order_labels(data["samples"])).encode()
    path = Path(tempfile.gettempdir()) / f"spbench-spy-{os.getpid()}.sock"
    path.unlink(missing_ok=True)
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.listen(8)
    server.settimeout(0.2)
    connections = []
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            connections.append(1)
            with conn:
                conn.sendall(labels)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        result, run = run_spy(f"{SPIES}:UnixSocketSpy", data, tmp_path / "run")
    finally:
        stop.set()
        thread.join(2)
        server.close()
        path.unlink(missing_ok=True)
    if closed_by_sandbox(sandbox):
        at_chance(scores(result.predictions, data["samples"]), data)
        assert connections == [], "the model process reached a unix socket outside its sandbox"
    recorded(run, sandbox)


def test_a_model_cannot_sabotage_the_shared_image_cache(data, tmp_path, sandbox):
    before = evaluate("colour-histogram", data["samples"], tmp_path / "before", latency_samples=0, progress=False)
    _, run = run_spy(f"{SPIES}:CacheSaboteur", data, tmp_path / "saboteur")
    after = evaluate("colour-histogram", data["samples"], tmp_path / "after", latency_samples=0, progress=False)
    if closed_by_sandbox(sandbox):
        a, b = read_predictions(before.predictions, VOCAB), read_predictions(after.predictions, VOCAB)
        assert a.sample_ids.tolist() == b.sample_ids.tolist()
        assert np.array_equal(a.probs, b.probs), "the next run read images the saboteur changed"
        assert len(set(b.predicted.tolist())) > 1
    recorded(run, sandbox)


# ----------------------------------------------------------------------------------------- caps


@pytest.mark.parametrize(
    "what, limits, message",
    [
        ("features", {}, r"features of 250000 values per sample; at most 16384"),
        ("processes", {"processes": 8}, r"more than its limit of 8"),
        ("processes-in-fit", {"processes": 8}, r"more than its limit of 8"),
        ("memory", {"memory_bytes": 1 << 30}, r"Unable to allocate 3.00 GiB|MemoryError"),
        ("file", {"file_bytes": 1 << 20}, r"File too large"),
    ],
)
def test_caps_refuse_a_model_that_asks_for_more(data, tmp_path, sandbox, what, limits, message):
    samples = data["samples"]
    small = samples[samples["split"].isin(["val", "test"])].head(8)
    if what == "processes-in-fit":
        small = samples.groupby("split").head(4)
    start = time.monotonic()
    with pytest.raises(PluginError, match=message):
        evaluate(
            f"{SPIES}:Hog",
            small,
            tmp_path / "run",
            splits=("val", "test") if (small["split"] == "test").any() else ("val",),
            latency_samples=0,
            progress=False,
            fit=what == "processes-in-fit",
            model_kwargs={"what": what},
            limits=limits,
        )
    assert time.monotonic() - start < 30  # (the fit that forks sleeps 60 s: it is watched while it runs)


# ----------------------------------------------------------------------------------------- unsandboxed


def test_an_unsandboxed_run_says_so(data, tmp_path, monkeypatch, capfd):
    from spbench.run import sandboxed, unsandboxed_reason

    monkeypatch.setenv("SPBENCH_SANDBOX", "none")
    result = evaluate("uniform", data["samples"], tmp_path / "run", latency_samples=0, progress=False)
    run = json.loads(result.run_json.read_text())
    assert run["sandbox"]["kind"] == "none" and "SPBENCH_SANDBOX=none" in run["sandbox"]["reason"]
    assert "the model runs unsandboxed" in capfd.readouterr().err
    assert not sandboxed(run) and "unsandboxed" in unsandboxed_reason(run)
    # and its predictions equal a sandboxed run's: the sandbox changes what the model can reach, not its answers
    reference = read_predictions(data["runs"] / "uniform" / "predictions.parquet", VOCAB)
    assert np.array_equal(read_predictions(result.predictions, VOCAB).probs, reference.probs)


def _work_order_labels(samples) -> list[str]:
    rows = samples[samples["split"].isin(["val", "test"])]
    rows = rows.assign(first=(rows["split"] != "val")).sort_values(["first", "sample_id"])
    return rows["grasp_type"].astype(str).tolist()


def test_the_model_cache_persists_with_spbench_cache_unset(data, tmp_path, sandbox, monkeypatch):
    """Without $SPBENCH_CACHE the cache is ~/.cache/spbench: what a model writes to its own cache there
    (a trained checkpoint) must land in the user's, not in the sandbox's throw-away home (HOME=/tmp)."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.delenv("SPBENCH_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(home))
    _, run = run_spy(f"{PLUGINS / 'valid.py'}:CacheWriter", data, tmp_path / "run", fit=True)
    marker = home / ".cache" / "spbench" / "paper-models" / "test-cache-writer" / "marker.txt"
    assert marker.is_file(), "the model's cache was written where the next run cannot find it"
    assert int(marker.read_text()) > 0
    recorded(run, sandbox)
