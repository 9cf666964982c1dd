"""`leaderboard reproduce` grants the reproduced tier only to a run whose model process was sandboxed (issue 21).

run.json's ``sandbox`` says what held the model process; a reproduction run without it (the key missing,
or ``"kind": "none"``, as on a machine without bubblewrap or with ``SPBENCH_SANDBOX=none``) is recorded
as not reproduced, with the reason, and the site keeps the entry "self-reported".
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spbench.cli import main
from spbench.data import datasets
from spbench.leaderboard.build import build_site
from spbench.run import evaluate
from spbench.submission import reproduce as reproduce_module
from spbench.submission.checks import load_submission
from spbench.submission.ledger import read_ledger
from spbench.submission.make import make_submission
from spbench.submission.verify import reproduction_status

SPLIT = "seed0"


@pytest.fixture(scope="module")
def entry(tmp_path_factory) -> Path:
    """The bundled `uniform` baseline as an entry on GraspSynth tiny seed0."""
    base = tmp_path_factory.mktemp("sandbox-entry")
    loaded = datasets.load_split_samples("graspsynth-v1", SPLIT, size="tiny")
    run = base / "runs" / f"uniform-{SPLIT}"
    dataset = {"dataset": "graspsynth-v1", "split": SPLIT, "size": "tiny", "split_hash": loaded.provenance.hash}
    evaluate(
        "uniform",
        loaded.samples,
        run,
        latency_samples=0,
        progress=False,
        split_hash=loaded.provenance.hash,
        dataset=dataset,
    )
    args = ["score", str(run / "predictions.parquet"), "--dataset", "graspsynth-v1", "--split", SPLIT, "--size"]
    assert main([*args, "tiny", "--out", str(run / "scores"), "--bootstrap", "10", "--no-figures"]) == 0
    return make_submission([run], base / "subs", authors=["A"], licence="MIT").path


def _reproduce(entry: Path, ledger: Path, capsys) -> tuple[int, str]:
    args = ["leaderboard", "reproduce", entry.name, "--submissions", str(entry.parent), "--ledger", str(ledger)]
    try:
        code = main([*args, "--quiet"])
    except SystemExit as exit:  # the command's "not reproduced" exit
        code = int(exit.code or 0)
    return code, capsys.readouterr().out


def test_an_unsandboxed_reproduction_grants_no_tier_and_says_why(entry, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SPBENCH_SANDBOX", "none")  # the sandbox off, as on a machine that cannot build it
    ledger = tmp_path / "ledger.json"
    code, out = _reproduce(entry, ledger, capsys)
    (record,) = read_ledger(ledger).values()
    assert code == 1 and "NOT reproduced" in out and "sandbox" in out
    assert record["reproduced"] is False and record["sandboxed"] is False and "sandbox" in record["reason"]
    assert record["seeds"][SPLIT]["max_abs_difference"] == 0.0  # the same predictions: the tier is withheld anyway
    sub = load_submission(entry)
    assert reproduction_status(entry, sub.seeds, ledger) == "self-reported"
    build_site(entry.parent, tmp_path / "site", ledger=ledger)
    assert "✓ reproduced" not in (tmp_path / "site" / "index.html").read_text()
    page = (tmp_path / "site" / "submissions" / f"{entry.name}.html").read_text()
    assert "run again was not sandboxed, so it grants no tier" in page


def test_a_run_json_without_the_sandbox_key_counts_as_unsandboxed(entry, tmp_path, monkeypatch, capsys):
    real = reproduce_module.evaluate

    def without_key(spec, samples, out, **kw):  # a runner that records nothing about a sandbox
        result = real(spec, samples, out, **kw)
        run = json.loads((Path(out) / "run.json").read_text())
        run.pop("sandbox", None)
        (Path(out) / "run.json").write_text(json.dumps(run))
        return result

    monkeypatch.setattr(reproduce_module, "evaluate", without_key)
    code, out = _reproduce(entry, tmp_path / "ledger.json", capsys)
    (record,) = read_ledger(tmp_path / "ledger.json").values()
    assert code == 1 and record["reproduced"] is False and record["seeds"][SPLIT]["sandbox"] == "none"


def test_a_sandboxed_reproduction_grants_the_tier(entry, tmp_path, monkeypatch, capsys):
    real = reproduce_module.evaluate

    def boxed(spec, samples, out, **kw):
        result = real(spec, samples, out, **kw)
        run = json.loads((Path(out) / "run.json").read_text())
        if run.get("sandbox", {}).get("kind") != "bubblewrap":  # this machine has no sandbox: record one by hand
            run["sandbox"] = {"kind": "bubblewrap", "version": "test"}
            (Path(out) / "run.json").write_text(json.dumps(run))
        return result

    monkeypatch.setattr(reproduce_module, "evaluate", boxed)
    code, out = _reproduce(entry, tmp_path / "ledger.json", capsys)
    (record,) = read_ledger(tmp_path / "ledger.json").values()
    assert code == 0 and record["reproduced"] is True and record["sandboxed"] is True and "reason" not in record
    assert reproduction_status(entry, load_submission(entry).seeds, tmp_path / "ledger.json") == "reproduced"


def test_a_ledger_record_that_does_not_say_it_was_sandboxed_grants_no_tier(entry, tmp_path):
    from spbench.submission import ledger as ledgers

    seeds = load_submission(entry).seeds
    checked = {s.name: {"reproduced": True, "predictions_sha256": s.predictions_sha256} for s in seeds}
    ledgers.record_reproduction(entry, {"reproduced": True, "seeds": checked}, tmp_path / "old.json")  # pre-sandbox
    assert reproduction_status(entry, seeds, tmp_path / "old.json") == "self-reported"
    ledgers.record_reproduction(entry, {"reproduced": True, "sandboxed": True, "seeds": checked}, tmp_path / "new.json")
    assert reproduction_status(entry, seeds, tmp_path / "new.json") == "reproduced"
