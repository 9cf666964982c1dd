"""Leaderboard tables (ties, never mixing splits, chance) and the static site builder."""

import base64
import datetime as dt
import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spbench.cli import COMMANDS, main
from spbench.data.datasets import truth_table
from spbench.errors import InvalidSubmissionError, OutputExistsError
from spbench.leaderboard import build as site
from spbench.leaderboard.ranking import rank_with_ties
from spbench.leaderboard.tables import Entry, build_tables, table_records
from spbench.leaderboard.values import Value, mean_values, seed_values
from spbench.submission.checks import SeedScores, Submission
from spbench.submission.make import make_submission
from spbench.submission.meta import SubmissionMeta
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")
CHANCE = 1 / 13


# ------------------------------------------------------------------ ranking with ties


def test_rank_hand_worked():
    # A [.80,.90]  B [.85,.95]  C [.60,.70]  D [.65,.84]  E no interval
    # beaten by: A none, B none, C by A and B (lows .80,.85 > .70), D by B only (.85 > .84; A's .80 is not)
    lows = [0.80, 0.85, 0.60, 0.65, math.nan]
    highs = [0.90, 0.95, 0.70, 0.84, math.nan]
    assert rank_with_ties(lows, highs) == [1, 1, 3, 2, None]


def test_overlapping_tie_and_disjoint_are_ordered():
    assert rank_with_ties([0.5, 0.6], [0.6, 0.7]) == [1, 1]  # touching intervals overlap
    assert rank_with_ties([0.5, 0.61], [0.6, 0.7]) == [2, 1]  # disjoint: ordered
    assert rank_with_ties([0.1, 0.2, 0.3], [0.15, 0.25, 0.35]) == [3, 2, 1]


def test_lower_is_better():
    # ECE: smaller is better; [.01,.02] lies entirely below [.05,.08]
    assert rank_with_ties([0.05, 0.01, 0.015], [0.08, 0.02, 0.06], higher_is_better=False) == [2, 1, 1]


def _loop_ranks(lows, highs):
    out = []
    for i in range(len(lows)):
        if not (math.isfinite(lows[i]) and math.isfinite(highs[i])):
            out.append(None)
            continue
        better = 0
        for j in range(len(lows)):
            if math.isfinite(lows[j]) and math.isfinite(highs[j]) and lows[j] > highs[i]:
                better += 1
        out.append(better + 1)
    return out


intervals = st.lists(
    st.tuples(st.floats(0, 1), st.floats(0, 0.3)).map(lambda t: (t[0], min(1.0, t[0] + t[1]))), min_size=1, max_size=12
)


@settings(max_examples=150, deadline=None)
@given(intervals)
def test_rank_properties(pairs):
    lows = [p[0] for p in pairs]
    highs = [p[1] for p in pairs]
    ranks = rank_with_ties(lows, highs)
    assert ranks == _loop_ranks(lows, highs)  # an independent plain loop
    n = len(pairs)
    assert ranks[int(np.argmax(lows))] == 1  # nothing can lie above the highest lower bound
    for i in range(n):
        assert 1 <= ranks[i] <= n
        for j in range(n):
            if lows[j] > highs[i]:  # disjoint, j above i: strictly ordered
                assert ranks[j] < ranks[i]
            if lows[j] <= highs[i] and lows[i] <= highs[j]:  # overlapping: neither counts against the other
                assert ranks[i] == 1 + sum(lows[k] > highs[i] for k in range(n) if k != j)


# ------------------------------------------------------------------ synthetic submissions (pure)


def fake_scores(
    sp, sp_low, sp_high, *, size="small", seed=0, digest=None, conv=0.9, ece_unseen=0.2, calibrated=0.1, vocab=None
):
    digest = digest or hashlib.sha256(f"{size}{seed}".encode()).hexdigest()
    vocab = vocab or {"name": "v1", "grasp_types": list(V1.ids)}
    side = {"expected_calibration_error": 0.05}
    return {
        "schema_version": 1,
        "toolkit_version": "0.1.0",
        "vocabulary": vocab,
        "chance": CHANCE,
        "split": {
            "dataset": "graspsynth-v1",
            "size": size,
            "split": f"seed{seed}",
            "split_hash": digest,
            "dataset_version": "graspsynth-1.0",
        },
        "semantic_projection_accuracy": {"estimate": sp, "low": sp_low, "high": sp_high},
        "conventional_accuracy": {"estimate": conv, "low": conv - 0.05, "high": conv + 0.05},
        "calibration": {
            "raw": {
                "available": True,
                "sides": {
                    "seen": side,
                    "unseen": {
                        "expected_calibration_error": ece_unseen,
                        "negative_log_likelihood": 2.0,
                        "brier_score": 0.8,
                    },
                },
            },
            "temperature": {
                "available": True,
                "sides": {"seen": side, "unseen": {"expected_calibration_error": calibrated}},
            },
            "density_aware": {"available": False, "reason": "needs features"},
        },
    }


def fake_submission(name, seeds, *, uses_depth=False):
    meta = SubmissionMeta(
        format="spbench-submission/1",
        name=name,
        version="1",
        authors=("A",),
        roles=("edge",),
        parameters=10,
        uses_focus_point=True,
        uses_depth=uses_depth,
        latency_source="measured",
        licence="MIT",
        date=dt.date(2025, 1, 1),
        toolkit_version="0.1.0",
        seeds={f"seed{i}": {"split_hash": s["split"]["split_hash"]} for i, s in seeds},
    )
    return Submission(
        path=Path(name),
        meta=meta,
        seeds=tuple(
            SeedScores(
                name=f"seed{i}",
                index=i,
                scores=s,
                split_hash=s["split"]["split_hash"],
                custom_split=False,
                frozen_split=f"graspsynth-v1/{s['split']['size']}/seed{i}",
            )
            for i, s in seeds
        ),
    )


def test_seed_values_and_mean_over_seeds():
    a = fake_scores(0.40, 0.35, 0.45, seed=0, conv=0.9)
    b = fake_scores(0.50, 0.41, 0.55, seed=1, conv=0.8)
    per_seed = [seed_values(a), seed_values(b)]
    assert per_seed[0]["gap"].estimate == pytest.approx(0.5)
    mean = mean_values(per_seed)
    sp = mean["semantic_projection_accuracy"]
    assert sp.estimate == pytest.approx(0.45)
    assert sp.std == pytest.approx(np.std([0.40, 0.50], ddof=1))
    assert (sp.low, sp.high) == (pytest.approx(0.38), pytest.approx(0.50))  # mean of the bounds
    assert mean["gap"].estimate == pytest.approx(0.4)
    assert math.isnan(mean_values(per_seed[:1])["semantic_projection_accuracy"].std)  # one seed: no std


def test_tables_rank_with_ties_and_show_chance():
    subs = [
        fake_submission("a", [(0, fake_scores(0.60, 0.50, 0.70))]),
        fake_submission("b", [(0, fake_scores(0.55, 0.45, 0.65))], uses_depth=True),
        fake_submission("c", [(0, fake_scores(0.20, 0.10, 0.30))]),
        fake_submission("d", [(0, fake_scores(0.09, 0.05, 0.12))]),
    ]
    (table,) = build_tables(subs)
    # c [.10,.30] and d [.05,.12] overlap: both are beaten by a and b only
    assert [(e.name, e.rank) for e in table.entries] == [("a", 1), ("b", 1), ("c", 3), ("d", 3)]
    assert table.chance == pytest.approx(CHANCE)
    by_name = {e.name: e for e in table.entries}
    assert by_name["d"].above_chance is False and by_name["c"].above_chance is True
    assert by_name["b"].uses_depth
    assert by_name["a"].best_calibrator == "temperature"  # density_aware is not available


def test_different_sizes_and_seed_sets_never_share_a_table():
    subs = [
        fake_submission("tiny-model", [(0, fake_scores(0.5, 0.4, 0.6, size="tiny"))]),
        fake_submission("small-model", [(0, fake_scores(0.5, 0.4, 0.6, size="small"))]),
        fake_submission("three-seeds", [(i, fake_scores(0.5, 0.4, 0.6, size="small", seed=i)) for i in range(3)]),
    ]
    tables = build_tables(subs)
    mains = [t for t in tables if t.kind == "main"]
    for t in tables:
        sizes = {s.split["size"] for sub in subs for s in sub.seeds if sub.name in {e.name for e in t.entries}}
        assert len(sizes) == 1 and sizes == {t.size}
        assert len(set(t.split_hashes)) == len(t.split_hashes)
    assert sorted(len(t.split_hashes) for t in mains) == [1, 1, 3]
    assert {tuple(e.name for e in t.entries) for t in mains} == {("tiny-model",), ("small-model",), ("three-seeds",)}
    # the small seed0 table compares small-model with three-seeds' seed0, on one split hash
    seed_tables = [t for t in tables if t.kind == "seed"]
    assert [(t.seeds, t.size, sorted(e.name for e in t.entries)) for t in seed_tables] == [
        (("seed0",), "small", ["small-model", "three-seeds"]),
        (("seed1",), "small", ["three-seeds"]),
        (("seed2",), "small", ["three-seeds"]),
    ]
    assert len({t.id for t in tables}) == len(tables)


def test_vocabularies_are_not_mixed():
    other = {"name": "v1", "grasp_types": list(V1.ids)[::-1]}
    subs = [
        fake_submission("x", [(0, fake_scores(0.5, 0.4, 0.6))]),
        fake_submission("y", [(0, fake_scores(0.5, 0.4, 0.6, vocab=other))]),
    ]
    assert len([t for t in build_tables(subs) if t.kind == "main"]) == 2


def test_records_are_flat():
    subs = [
        fake_submission("a", [(0, fake_scores(0.6, 0.5, 0.7))]),
        fake_submission("b", [(0, fake_scores(0.4, 0.3, 0.45))]),
    ]
    rows = table_records(build_tables(subs))
    assert [(r["name"], r["rank"]) for r in rows] == [("a", 1), ("b", 2)]
    assert rows[0]["semantic_projection_accuracy_low"] == 0.5 and rows[0]["chance"] == pytest.approx(CHANCE)


# ------------------------------------------------------------------ HTML


def malicious_entry(name):
    v = Value(0.5, low=0.4, high=0.6)
    return Entry(
        name=name,
        version="<i>1</i>",
        roles=("edge",),
        parameters=1,
        uses_focus_point=True,
        uses_depth=True,
        latency_source="<img src=x onerror=alert(2)>",
        seeds=("seed0",),
        values={
            k: v
            for k in ("semantic_projection_accuracy", "conventional_accuracy", "gap", "ece_seen_raw", "ece_unseen_raw")
        },
        rank=1,
        above_chance=True,
    )


def test_html_escapes_a_malicious_model_name():
    from dataclasses import replace

    (table,) = build_tables([fake_submission("a", [(0, fake_scores(0.6, 0.5, 0.7))])])
    evil = '"><script>alert(1)</script>'
    table = replace(table, entries=(malicious_entry(evil),))
    html = site.render_index([table], [], toolkit_version="0.1.0")
    assert "<script>alert(1)" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<img src=x" not in html and "<i>1</i>" not in html
    assert len(re.findall(r"<script\b", html)) == 1  # only the builder's own inline script
    assert "depth" in html


def test_csp_allows_only_the_inline_script():
    (table,) = build_tables([fake_submission("a", [(0, fake_scores(0.6, 0.5, 0.7))])])
    html = site.render_index([table], [], toolkit_version="0.1.0")
    script = re.search(r"<script>(.*?)</script>", html, re.DOTALL).group(1)
    digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
    csp = re.search(r'Content-Security-Policy" content="([^"]+)"', html).group(1)
    assert f"script-src 'sha256-{digest}'" in csp and "default-src 'none'" in csp
    assert not re.search(r'(src|href)="(https?:)?//', html)  # no external resources


# ------------------------------------------------------------------ building the site from real folders


def make_run(base: Path, name: str, seed: int, size: str, strength: float, uses_depth=False) -> Path:
    truth = truth_table("graspsynth-v1", f"seed{seed}", size=size)
    rng = np.random.default_rng(seed + int(10 * strength))
    labels = V1.encode(truth["grasp_type"])
    probs = rng.dirichlet(np.ones(13), size=len(truth))
    probs[np.arange(len(truth)), labels] += rng.random(len(truth)) * strength
    probs /= probs.sum(axis=1, keepdims=True)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    run = base / f"{name}-seed{seed}"
    run.mkdir(parents=True)
    frame.to_parquet(run / "predictions.parquet", index=False)
    meta = {
        "name": name,
        "version": "1",
        "parameters": 100,
        "roles": ["edge"],
        "uses_focus_point": True,
        "uses_depth": uses_depth,
        "latency_source": "measured",
        "vocabulary": "v1",
        "description": "<b>bold</b> & <script>alert('x')</script>",
    }
    (run / "run.json").write_text(json.dumps({"model": meta}))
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
    (run / "scores" / "reliability_unseen.png").write_bytes(b"\x89PNG\r\n\x1a\n fake")
    return run


@pytest.fixture(scope="module")
def submissions(tmp_path_factory):
    base = tmp_path_factory.mktemp("lb")
    subs = base / "submissions"
    for name, strength, size, depth in (
        ("strong", 3.0, "tiny", False),
        ("weak", 0.3, "tiny", True),
        ("small-one", 2.0, "small", False),
    ):
        run = make_run(base / "runs", name, 0, size, strength, depth)
        make_submission(
            [run],
            subs,
            authors=["Eve <script>alert(3)</script>"],
            licence="MIT",
            paper="<a href='javascript:alert(4)'>paper</a>",
        )
    return subs


def test_build_site(submissions, tmp_path):
    result = site.build_site(submissions, tmp_path / "site")
    out = result.out
    assert result.n_submissions == 3 and result.n_tables == 2  # tiny seed0 and small seed0: never mixed
    index = (out / "index.html").read_text()
    for name in ("strong", "weak", "small-one"):
        assert f'href="submissions/{name}.html"' in index
        assert (out / "submissions" / f"{name}.html").is_file()
        assert (out / "submissions" / name / "seed0" / "scores.json").is_file()
        assert not (out / "submissions" / name / "seed0" / "figures").exists()  # submitted figures: never published
    page = (out / "submissions" / "strong.html").read_text()
    assert "alert(3)" in page and "<script>alert(3)" not in page and "<script>alert('x')" not in page
    assert "javascript:" not in page.replace("&#39;javascript:", "")  # the citation is text, not a link
    frame = pd.read_csv(out / "leaderboard.csv")
    assert sorted(frame["name"]) == ["small-one", "strong", "weak"]
    assert frame.groupby("table")["size"].nunique().max() == 1
    doc = json.loads((out / "leaderboard.json").read_text())
    assert doc["format"] == "spbench-leaderboard/2" and len(doc["tables"]) == 2
    assert "paired bootstrap" in doc["ranking_rule"]
    tiny = next(t for t in doc["tables"] if t["size"] == "tiny")
    assert [e["name"] for e in tiny["entries"]] == ["strong", "weak"]
    assert tiny["entries"][1]["uses_depth"] is True
    assert (out / "static" / "style.css").is_file()


def test_build_refuses_non_empty_out_and_foreign_folders(submissions, tmp_path):
    out = tmp_path / "site"
    site.build_site(submissions, out)
    with pytest.raises(OutputExistsError, match="--force"):
        site.build_site(submissions, out)
    site.build_site(submissions, out, force=True)
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputExistsError, match="not a leaderboard site"):
        site.build_site(submissions, foreign, force=True)
    assert (foreign / "thesis.tex").read_text() == "years of work"


def test_failed_build_leaves_the_old_site_intact(submissions, tmp_path, monkeypatch):
    out = tmp_path / "site"
    site.build_site(submissions, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(site, "render_submission", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        site.build_site(submissions, out, force=True)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]  # no temporary folders left


def test_invalid_submission_stops_the_build_before_writing(submissions, tmp_path):
    import shutil

    subs = tmp_path / "subs"
    shutil.copytree(submissions, subs)
    meta = subs / "weak" / "submission.yaml"
    meta.write_text(meta.read_text().replace("licence:", "licnse:"))
    with pytest.raises(InvalidSubmissionError, match="'licnse'"):
        site.build_site(subs, tmp_path / "site")
    assert not (tmp_path / "site").exists()


def test_empty_leaderboard(tmp_path):
    (tmp_path / "subs").mkdir()
    result = site.build_site(tmp_path / "subs", tmp_path / "site")
    assert "No submissions yet" in (result.out / "index.html").read_text()


def test_cli_build(submissions, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(COMMANDS, "leaderboard", "spbench.cli.submit:leaderboard")
    out = tmp_path / "site"
    assert main(["leaderboard", "build", "--submissions", str(submissions), "--out", str(out)]) == 0
    assert "3 submissions, 2 tables" in capsys.readouterr().out
    assert main(["leaderboard", "build", "--submissions", str(submissions), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def test_committed_baseline_submissions_are_valid_and_build(tmp_path):
    """The repository's submissions/ (the bundled baselines on GraspSynth small) stay valid."""
    from pathlib import Path

    from spbench.cli import main

    root = Path(__file__).resolve().parents[1] / "submissions"
    assert main(["leaderboard", "validate", str(root)]) == 0
    assert main(["leaderboard", "build", "--submissions", str(root), "--out", str(tmp_path / "site")]) == 0
    html = (tmp_path / "site" / "index.html").read_text()
    assert "attribute-bottleneck" in html and "efficientnet-lite0-probe" in html
    # honest metadata: trainable and total parameters, pretraining for the filter, the source of a baseline
    import yaml

    probe = yaml.safe_load((root / "efficientnet-lite0-probe" / "submission.yaml").read_text())["model"]
    assert probe["total_parameters"] > 100 * probe["parameters"]  # a frozen backbone under a small head
    assert f'title="{probe["parameters"]} trainable of {probe["total_parameters"]}' in html
    assert 'data-pretraining="pretrained"' in html and 'data-pretraining="scratch"' in html
    page = (tmp_path / "site" / "submissions" / "efficientnet-lite0-probe.html").read_text()
    assert "ImageNet-1k" in page and "<code>baselines/efficientnet_probe.py</code>" in page
    assert (root.parent / "baselines" / "efficientnet_probe.py").is_file()
    assert "trained from scratch" in (tmp_path / "site" / "submissions" / "uniform.html").read_text()


def test_committed_metadata_matches_the_bundled_models():
    """submission.yaml's parameter counts, backbone and pretraining are what the plugins declare."""
    from pathlib import Path

    import yaml

    pytest.importorskip("torch")
    from spbench.run.registry import load_model

    root = Path(__file__).resolve().parents[1] / "submissions"
    for name in ("uniform", "colour-histogram", "efficientnet-lite0-probe", "attribute-bottleneck"):
        meta = yaml.safe_load((root / name / "submission.yaml").read_text())["model"]
        model = (
            load_model(name).metadata if name in ("uniform", "colour-histogram", "efficientnet-lite0-probe") else None
        )
        if model is None:
            continue  # attribute-bottleneck renders its corpus when built: checked by its own tests
        assert (meta["parameters"], meta.get("total_parameters", meta["parameters"])) == (
            model.parameters,
            model.total_parameters if model.total_parameters is not None else model.parameters,
        )
        assert meta.get("backbone") == model.backbone and meta["pretraining"] == model.pretraining


def test_latency_hardware_names_the_device_or_the_cpu():
    from spbench.leaderboard.tables import _latency_hardware

    class Seed:
        def __init__(self, record):
            self.records = {"latency.json": record}

    gpu = {"device": {"type": "cuda", "device": "cuda:0", "name": "NVIDIA H100 80GB HBM3"}, "threads": 1}
    assert _latency_hardware([Seed(gpu)]) == "NVIDIA H100 80GB HBM3, 1 thread"
    assert _latency_hardware([Seed({"cpu": {"model": "AMD EPYC"}, "threads": 4})]) == "AMD EPYC, 4 threads"
    assert _latency_hardware([Seed({})]) == ""
