"""HGN pairs on the leaderboard: computed from published predictions, equal to `spbench score --cloud`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from spbench.cli import main
from spbench.data.datasets import truth_table
from spbench.errors import InvalidSubmissionError
from spbench.io import file_sha256, to_jsonable
from spbench.leaderboard.pairs import PAIRS_DIR, candidate_pairs, compute_pairs, load_pairs, pair_rows
from spbench.submission.checks import load_submissions
from spbench.submission.make import make_submission
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


def _run(base: Path, name: str, role: str, strength: float) -> Path:
    truth = truth_table("graspsynth-v1", "seed0", size="tiny")
    rng = np.random.default_rng(int(strength * 10))
    labels = V1.encode(truth["grasp_type"])
    probs = rng.dirichlet(np.ones(13), size=len(truth))
    probs[np.arange(len(truth)), labels] += rng.random(len(truth)) * strength
    probs /= probs.sum(axis=1, keepdims=True)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    run = base / f"{name}-seed0"
    run.mkdir(parents=True)
    frame.to_parquet(run / "predictions.parquet", index=False)
    meta = {
        "name": name,
        "version": "1",
        "parameters": 1,
        "roles": [role],
        "uses_focus_point": True,
        "uses_depth": False,
        "latency_source": "measured",
        "vocabulary": "v1",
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
                "seed0",
                "--size",
                "tiny",
                "--out",
                str(run / "scores"),
                "--bootstrap",
                "40",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    return run


@pytest.fixture(scope="module")
def subs(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("pairs")
    for name, role, strength in (("edgy", "edge", 0.8), ("cloudy", "cloud", 2.5)):
        make_submission([_run(base / "runs", name, role, strength)], base / "subs", authors=["A"], licence="MIT")
    return base / "subs"


def test_pairs_equal_the_hgn_analysis_of_score_cloud(subs, tmp_path):
    loaded = load_submissions(subs)
    assert [(e.name, c.name) for e, c in candidate_pairs(loaded)] == [("edgy", "cloudy")]
    compute_pairs(loaded, subs, echo=lambda *_: None)
    rows = {r["calibrator"]: r for r in pair_rows(load_pairs(subs, loaded))}
    assert set(rows) == {"raw", "temperature"}
    # the same analysis through the command a user runs
    out = tmp_path / "hgn"
    cloud = subs / "cloudy" / "seed0" / "predictions.parquet"
    assert (
        main(
            [
                "score",
                str(subs / "edgy" / "seed0" / "predictions.parquet"),
                "--dataset",
                "graspsynth-v1",
                "--split",
                "seed0",
                "--size",
                "tiny",
                "--cloud",
                str(cloud),
                "--latency",
                "paper",
                "--bootstrap",
                "40",
                "--calibrators",
                "temperature",
                "--no-figures",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    hgn = json.loads((out / "scores.json").read_text())["hgn"]
    for cal in ("raw", "temperature"):
        sel = hgn["calibrators"][cal]["test"]["no_deadline"]["selected"]
        assert rows[cal]["selected_accuracy"]["estimate"] == pytest.approx(sel["accuracy"])
        assert rows[cal]["selected_threshold"] == pytest.approx(sel["threshold"])
        assert rows[cal]["mean_latency_ms"] == pytest.approx(sel["mean_latency_ms"])
        assert rows[cal]["uui_selected"]["low"] == pytest.approx(sel["uui_interval"]["low"])
        curve = hgn["calibrators"][cal]["test"]["no_deadline"]["uui_curve"]
        assert rows[cal]["uui_min"] == pytest.approx(curve["minimum"])


def test_a_pair_of_changed_predictions_is_refused_until_recomputed(subs, tmp_path):
    import shutil

    copy = tmp_path / "subs"
    shutil.copytree(subs, copy)
    loaded = load_submissions(copy)
    compute_pairs(loaded, copy, echo=lambda *_: None)
    path = copy / "cloudy" / "seed0" / "predictions.parquet"
    frame = pd.read_parquet(path)
    frame[list(V1.ids)] = np.roll(frame[list(V1.ids)].to_numpy(), 1, axis=1)
    frame.to_parquet(path, index=False)
    meta = yaml.safe_load((copy / "cloudy" / "submission.yaml").read_text())
    meta["seeds"]["seed0"]["predictions_sha256"] = file_sha256(path)
    (copy / "cloudy" / "submission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    # (its scores.json no longer matches either; the pair check does not depend on that)
    from spbench.submission.checks import submission_problems

    cloudy, _ = submission_problems(copy / "cloudy", rescore=False)
    edgy, _ = submission_problems(copy / "edgy", rescore=False)
    with pytest.raises(InvalidSubmissionError, match="other predictions than the pair was computed from"):
        load_pairs(copy, [edgy, cloudy])
    assert (copy / PAIRS_DIR / "edgy+cloudy" / "pair.json").is_file()


def test_site_shows_the_hgn_table(subs, tmp_path):
    from spbench.leaderboard.build import build_site

    loaded = load_submissions(subs)
    compute_pairs(loaded, subs, echo=lambda *_: None)
    result = build_site(subs, tmp_path / "site")
    assert result.n_pairs == 1
    html = (tmp_path / "site" / "index.html").read_text()
    assert 'id="hgn-pairs"' in html and "edgy</a> + <a" in html
    frame = pd.read_csv(tmp_path / "site" / "hgn_pairs.csv")
    assert set(frame["calibrator"]) == {"raw", "temperature"} and set(frame["pair"]) == {"edgy+cloudy"}


def test_pair_pages_draw_the_same_bytes_from_the_rescored_result(subs):
    """The site's pair task starts each seed's analysis from the result validation re-scored: its numbers and
    figures are those an analysis from scratch gives, and its numbers those `leaderboard pairs` writes."""
    from spbench.leaderboard.build import pair_page_task
    from spbench.submission.verify import rescored_for

    loaded = load_submissions(subs)
    compute_pairs(loaded, subs, echo=lambda *_: None)
    (written,) = load_pairs(subs, loaded)
    by_name = {s.name: s for s in loaded}
    edge = by_name["edgy"]
    scored = {s.name: rescored_for(s.predictions_sha256, s.scores) for s in edge.seeds}
    assert all(v is not None for v in scored.values())  # validation re-scored the frozen-split entry here
    fresh_pair, fresh = pair_page_task(edge, by_name["cloudy"])
    again_pair, again = pair_page_task(edge, by_name["cloudy"], scored)
    assert len(fresh) >= 5 and again == fresh
    assert json.dumps(to_jsonable(again_pair.seeds), sort_keys=True) == json.dumps(
        to_jsonable(fresh_pair.seeds), sort_keys=True
    )
    assert json.dumps(to_jsonable(again_pair.seeds), sort_keys=True) == json.dumps(
        to_jsonable(written.seeds), sort_keys=True
    )


FIGURE = """
import sys
from spbench.leaderboard import plots
plt = plots._pyplot()
fig, ax = plt.subplots(figsize=(3, 2))
ax.plot([0, 1, 2], [2, 0, 1], label="a line")
ax.fill_between([0, 1, 2], [0, 0, 0], [1, 2, 1], alpha=0.3)
ax.set_title("one figure")
ax.legend()
sys.stdout.write(plots.figure_svg(fig))
"""


def test_site_svgs_are_the_same_bytes_in_any_process():
    """The pair pages are drawn on worker processes: an SVG carries no date and no per-process random ids
    (matplotlib salts them with a random UUID by default), so a figure's bytes do not depend on where it
    was drawn and two builds compare file by file."""
    import subprocess
    import sys

    namespace: dict = {}
    exec(FIGURE.replace("sys.stdout.write(", "svg = ("), namespace)  # noqa: S102 - the fixed figure above
    other = subprocess.run([sys.executable, "-c", FIGURE], capture_output=True, text=True, check=True).stdout
    assert other == namespace["svg"] and "clip-path" in other and "<dc:date>" not in other


def test_overview_plots_are_clean_svg_with_alt_text(subs, tmp_path):
    from spbench.leaderboard.build import build_site

    compute_pairs(load_submissions(subs), subs, echo=lambda *_: None)
    build_site(subs, tmp_path / "site")
    html = (tmp_path / "site" / "index.html").read_text()
    figures = sorted((tmp_path / "site" / "figures").glob("*.svg"))
    assert [f.name for f in figures] == [
        "hgn-accuracy-latency.svg",
        "main-graspsynth-v1-tiny-v1-seed0-sp-vs-conventional.svg",
    ]
    for figure in figures:
        text = figure.read_text()
        assert text.lstrip().startswith("<?xml") and "<svg" in text and "<script" not in text
        assert f'src="figures/{figure.name}"' in html
    assert html.count('alt="') >= 2 and html.count("<figcaption>") >= 2


def _declare(folder: Path, declaration) -> None:
    meta = yaml.safe_load((folder / "submission.yaml").read_text())
    meta["hgn_pairs"] = declaration
    (folder / "submission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def test_a_submission_declares_its_own_pair(subs, tmp_path):
    """Two edge entries: no automatic pair; edgy declares edgy+edgy2 (edgy2 acting as its cloud)
    with temperature scaling, so exactly that pair is computed, marked and shown on the site."""
    import shutil

    from spbench.leaderboard.build import build_site

    copy = tmp_path / "subs"
    shutil.copytree(subs, copy)
    shutil.rmtree(copy / PAIRS_DIR, ignore_errors=True)
    shutil.rmtree(copy / "cloudy")
    make_submission([_run(tmp_path / "runs", "edgy2", "edge", 2.5)], copy, authors=["B"], licence="MIT")
    assert candidate_pairs(load_submissions(copy)) == []
    _declare(copy / "edgy", [{"cloud": "edgy2", "calibrator": "temperature"}])
    loaded = load_submissions(copy)
    assert [(e.name, c.name) for e, c in candidate_pairs(loaded)] == [("edgy", "edgy2")]
    with pytest.raises(InvalidSubmissionError, match="declares; compute it"):
        load_pairs(copy, loaded)  # declared but not computed yet
    compute_pairs(loaded, copy, echo=lambda *_: None)
    (pair,) = load_pairs(copy, loaded)
    assert pair.declared_by == ("edgy",) and pair.declared_calibrators == ("temperature",)
    marks = {r["calibrator"]: r["declared_by"] for r in pair_rows([pair])}
    assert marks == {"raw": "", "temperature": "edgy"}
    build_site(copy, tmp_path / "site")
    html = (tmp_path / "site" / "index.html").read_text()
    assert html.count('class="badge declared" title=') == 1
    assert (
        "as its own HGN system (calibrator: temperature)"
        in (tmp_path / "site" / "pairs" / "edgy+edgy2.html").read_text()
    )
    frame = pd.read_csv(tmp_path / "site" / "hgn_pairs.csv", keep_default_na=False)  # an empty cell is ""
    assert dict(zip(frame["calibrator"], frame["declared_by"])) == {"raw": "", "temperature": "edgy"}


@pytest.mark.parametrize(
    "declaration,problem",
    [
        ([{"cloud": "nobody"}], "names 'nobody', which is not a submission here"),
        ([{"cloud": "edgy"}], "pairs the entry with itself"),
        ([{"cloud": "cloudy", "edge": "cloudy"}], "exactly one of"),
        ([{"cloud": "cloudy", "calibrator": "platt"}], "calibrator"),
        ([{"cloud": "cloudy", "latency": "fast"}], "latency"),
    ],
)
def test_a_bad_pair_declaration_is_refused(subs, tmp_path, declaration, problem):
    import shutil

    copy = tmp_path / "subs"
    shutil.copytree(subs, copy)
    _declare(copy / "edgy", declaration)
    with pytest.raises(InvalidSubmissionError, match=problem):
        candidate_pairs(load_submissions(copy))


def test_committed_pair_files_name_no_path_of_the_machine_that_made_them():
    """A built-in latency profile is recorded by name (its install path differs per machine and leaked into
    every pair.json); a committed pair file holds no absolute path."""
    import re

    root = Path(__file__).resolve().parents[1] / "submissions" / ".hgn-pairs"
    files = sorted(root.glob("*/pair.json"))
    assert files
    for path in files:
        text = path.read_text(encoding="utf-8")
        assert not re.search(r'"/(?:[^"/\s]+/)+', text), f"{path}: an absolute path"
        assert "built-in profile 'paper'" in text


def test_a_builtin_profile_is_named_not_located():
    from spbench.hgn.latency import load_profile

    model = load_profile("paper")
    descriptions = [model.edge.description, model.network.description, model.cloud.description]
    assert all(d.startswith("built-in profile 'paper': ") for d in descriptions), descriptions
