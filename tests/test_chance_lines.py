"""Chance is both lines (issue 25, point 5): the "≈ chance" badge and the plots use the higher of 1/K and
the train-majority class's accuracy on unseen types; the label-noise ceiling is drawn where labels are noisy.

The entries are real submissions of the photo folder of :func:`tests.test_real_data.make_photo_folder`
(colour-histogram on the manifest's own split column); only the chance lines recorded in their scores
are set here, the way a dataset with one dominant grasp records them.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import pytest
from test_real_data import make_photo_folder

from spbench.cli import main
from spbench.leaderboard.plots import sp_vs_conventional
from spbench.leaderboard.tables import build_tables
from spbench.submission.checks import load_submissions


@pytest.fixture(scope="module")
def entry(tmp_path_factory):
    root = tmp_path_factory.mktemp("chance")
    labels = make_photo_folder(root / "photos")
    run = root / "runs" / "ch-seed0"
    args = ["--manifest", str(labels), "--mapping", str(root / "photos" / "grasps.yaml"), "--split-column", "split"]
    quick = ["--bootstrap", "20", "--calibrators", "temperature", "--latency-samples", "0", "--no-figures"]
    assert main(["evaluate", "colour-histogram", *args, *quick, "--quiet", "--out", str(run)]) == 0
    subs = root / "subs"
    common = ["--author", "A. Tester", "--licence", "MIT", "--custom-split", "--out", str(subs)]
    assert main(["submit", str(run), "--name", "ch", *common]) == 0
    (sub,) = load_submissions(subs)
    return sub


def _with_lines(sub, *, sp, majority, ceiling=1.0):
    """``sub`` whose seed records SP ``sp`` = (estimate, low, high), 1/K = 0.2 and the given majority line."""
    seeds = []
    for seed in sub.seeds:
        scores = copy.deepcopy(seed.scores)
        scores["chance"] = 0.2
        scores["chance_lines"]["uniform"] = 0.2
        scores["chance_lines"]["majority_class"]["accuracy"]["unseen"] = majority
        scores["label_noise"]["test"]["ceiling"] = ceiling
        est, low, high = sp
        scores["semantic_projection_accuracy"].update(estimate=est, low=low, high=high)
        seeds.append(replace(seed, scores=scores))
    return replace(sub, seeds=tuple(seeds))


def _main(subs):
    (table,) = [t for t in build_tables(subs, paired=None) if t.kind == "main"]
    return table


def test_an_entry_on_the_train_majority_line_is_at_chance(entry):
    # before: only 1/K counted; an SP interval [0.25, 0.31] lies above 1/K = 0.2 and got no badge,
    # though always answering the train split's majority grasp scores 0.28
    table = _main([_with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.28)])
    assert table.majority == pytest.approx(0.28) and table.chance_line == pytest.approx(0.28)
    assert table.entries[0].above_chance is False
    # the same interval where the majority line lies below 1/K: above chance
    table = _main([_with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.15)])
    assert table.chance_line == pytest.approx(0.2) and table.entries[0].above_chance is True


def test_site_shows_the_majority_row_and_the_badge(entry):
    from spbench.leaderboard.build import render_index

    sub = _with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.28)
    html = render_index(build_tables([sub], paired=None), [sub], toolkit_version="test")
    assert 'class="chance-row majority-row"' in html and "28.0" in html
    assert 'class="badge chance"' in html.split("<tbody>", 1)[1].split("</tbody>", 1)[0]
    # where the majority line lies below 1/K there is no second row
    sub = _with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.15)
    assert "majority-row" not in render_index(build_tables([sub], paired=None), [sub], toolkit_version="test")


def test_plot_draws_both_chance_lines_and_the_noise_ceiling(entry):
    table = _main([_with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.28, ceiling=0.755)])
    assert table.noise_ceiling == pytest.approx(0.755)
    svg = sp_vs_conventional(table)
    assert 'id="chance"' in svg and 'id="majority"' in svg and 'id="noise-ceiling"' in svg
    assert "train majority class 28.0 %" in svg and "label-noise ceiling (unseen) 75.5 %" in svg
    # noise-free labels (GraspSynth): no ceiling line
    svg = sp_vs_conventional(_main([_with_lines(entry, sp=(0.28, 0.25, 0.31), majority=0.28)]))
    assert 'id="noise-ceiling"' not in svg
