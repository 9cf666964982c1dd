"""The pieces of the model process's sandbox (spbench.run.sandbox, spbench.run.process, issue 21).

The routes a hostile plugin takes are in tests/test_hostile_plugins.py; here: the limits' parsing, the
bwrap command line, which option paths may be shown to a model, the spec check that runs no plugin
code, and the latency phase's order.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spbench.errors import InvalidInputError, PluginError
from spbench.run import evaluate, work_order
from spbench.run.process import option_path_problem, plugin_paths
from spbench.run.registry import check_spec
from spbench.run.sandbox import SandboxLimits, bwrap_command, sandboxed, unsandboxed_reason
from tests.test_runner import samples  # noqa: F401 (the fixture: tiny PNGs and their table)

PLUGINS = Path(__file__).parent / "plugins"
REPO = Path(__file__).resolve().parents[1]


def test_limits_parse_sizes_and_refuse_unknown_keys():
    limits = SandboxLimits.parse(["memory=8G", "processes=64", "cpu=3600", "file=1.5M", "features=0"])
    assert limits.memory_bytes == 8 << 30 and limits.processes == 64 and limits.cpu_seconds == 3600
    assert limits.file_bytes == int(1.5 * (1 << 20)) and limits.features_per_sample == 0
    assert SandboxLimits().memory_bytes > 0  # the machine's memory by default
    with pytest.raises(InvalidInputError, match="KEY one of memory, processes"):
        SandboxLimits.parse(["ram=8G"])
    with pytest.raises(InvalidInputError, match="not a number"):
        SandboxLimits.parse(["memory=lots"])


def test_the_bwrap_command_unshares_everything_and_shows_no_checkout():
    args = bwrap_command(["python", "-m", "spbench.run", "3", "4"], inputs=REPO / "benchmark")
    for flag in ("--unshare-all", "--unshare-user", "--disable-userns", "--die-with-parent", "--new-session"):
        assert flag in args
    assert args[args.index("--cap-drop") + 1] == "ALL" and args[args.index("--uid") + 1] == "65534"
    assert args[args.index("--proc") + 1] == "/proc" and "--share-net" not in args
    shown = {args[i + 1] for i, a in enumerate(args) if a in ("--ro-bind", "--bind")}
    assert str(REPO) not in shown  # the checkout itself (splits/, submissions/, runs) is never bound
    assert not any(s.startswith(str(REPO / "splits")) or s.startswith(str(REPO / "submissions")) for s in shown)
    assert str(REPO / "benchmark") in shown  # spbench's own source (and here, as a stand-in, the inputs)
    assert "--share-net" in bwrap_command(["python"], network=True)


def test_option_paths_that_hold_answers_are_never_shown(tmp_path):
    run = tmp_path / "runs" / "old"
    run.mkdir(parents=True)
    (run / "truth.csv").write_text("sample_id,split,object_type,grasp_type\n")
    weights = tmp_path / "weights.pt"
    weights.write_bytes(b"\0")
    out = tmp_path / "out"
    assert option_path_problem(weights, protected=[out]) is None
    assert "holds a run" in option_path_problem(tmp_path / "runs", protected=[out])
    assert "truth.csv" in option_path_problem(run / "truth.csv", protected=[out])
    assert "may not name" in option_path_problem(Path("/"), protected=[out])
    assert "in or holds" in option_path_problem(tmp_path, protected=[out])
    with pytest.raises(PluginError, match="model option checkpoint="):
        plugin_paths(f"{PLUGINS / 'valid.py'}:ValidModel", {"checkpoint": str(tmp_path / "runs")}, protected=[out])
    assert weights in plugin_paths(f"{PLUGINS / 'valid.py'}:ValidModel", {"w": str(weights)}, protected=[out])


def test_check_spec_runs_no_plugin_code(tmp_path):
    marker = tmp_path / "ran"
    plugin = tmp_path / "plugin.py"
    plugin.write_text(f"open({str(marker)!r}, 'w').write('x')\nclass Model:\n    pass\n")
    check_spec(f"{plugin}:Model")
    with pytest.raises(PluginError, match="defines no 'Modle'"):
        check_spec(f"{plugin}:Modle")
    assert not marker.exists(), "check_spec ran the plugin's top-level code"


def test_a_run_json_without_a_sandbox_counts_as_unsandboxed():
    assert not sandboxed({}) and "records no sandbox" in unsandboxed_reason({})
    assert sandboxed({"sandbox": {"kind": "bubblewrap", "version": "0.12.0"}})
    assert unsandboxed_reason({"sandbox": {"kind": "bubblewrap"}}) is None


def test_the_latency_phase_times_samples_in_the_secret_order(samples, tmp_path, monkeypatch):  # noqa: F811
    monkeypatch.setenv("SPBENCH_SANDBOX_SHARE", str(tmp_path))
    result = evaluate(f"{PLUGINS / 'valid.py'}:ValidModel", samples, tmp_path / "run", latency_samples=50)
    timed = json.loads(result.latency.read_text())["sample_ids"]
    ordered = work_order(samples, ("val", "test"))["sample_id"].tolist()
    assert sorted(timed) == sorted(ordered)  # all 10 samples are timed (50 asked for) ...
    assert timed != ordered, "the latency phase ran in the work order (the split files' order)"  # 1 in 10!


def test_without_bwrap_on_the_path_the_sandbox_is_missing_and_says_why(tmp_path, monkeypatch):
    from spbench.run.sandbox import sandbox_status

    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no bwrap
    monkeypatch.delenv("SPBENCH_SANDBOX", raising=False)
    status = sandbox_status()
    assert status["kind"] == "none" and "bubblewrap (bwrap) is not installed" in status["reason"]


def test_a_model_drawing_a_figure_in_the_sandbox_gets_no_fontconfig_error():
    """The paper models draw their training curve inside the sandbox; without /etc/fonts every run printed
    "Fontconfig error: Cannot load default config file" on the user's terminal."""
    import subprocess
    import sys

    from spbench.run.sandbox import sandbox_status

    if sandbox_status()["kind"] != "bubblewrap":
        pytest.skip("no bubblewrap sandbox on this machine")
    draw = (
        "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt; "
        "fig = plt.figure(); fig.text(0.5, 0.5, 'epoch'); fig.savefig('/tmp/curve.png'); print('drawn')"
    )
    args = bwrap_command([sys.executable, "-c", draw], inputs=REPO / "benchmark")
    done = subprocess.run(args, capture_output=True, text=True, timeout=120, env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 0 and "drawn" in done.stdout, done.stderr[-2000:]
    assert "Fontconfig error" not in done.stderr, done.stderr[-2000:]
