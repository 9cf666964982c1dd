"""Your own split on the leaderboard (issue 25, point 4): ``spbench submit`` names ``--custom-split``,
seeds of one entry share one split design, and ``leaderboard pairs`` says why a pair was not formed.

The photo folder is :func:`tests.test_real_data.make_photo_folder`'s; each run is a bundled baseline
evaluated on a split of it (the manifest's own column, or the splitter's seed 1).
"""

from __future__ import annotations

import pytest
import yaml
from test_real_data import make_photo_folder

from spbench.cli import main

QUICK = ["--bootstrap", "20", "--calibrators", "temperature", "--latency-samples", "0", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def photo_runs(tmp_path_factory):
    """colour-histogram on the column split (seed0) and on splitter seed 1; uniform on the column split."""
    root = tmp_path_factory.mktemp("own-split")
    labels = make_photo_folder(root / "photos")
    data = ["--manifest", str(labels), "--mapping", str(root / "photos" / "grasps.yaml")]
    vocab = ["--vocabulary", str(root / "photos" / "cncr3.yaml")]
    runs = {
        "column": (["colour-histogram", *data, *vocab, "--split-column", "split"], "ch-seed0"),
        "splitter": (["colour-histogram", *data, *vocab, "--split", "1"], "ch-seed1"),
        "uniform": (
            ["uniform", *data, "-o", f"vocabulary={root / 'photos' / 'cncr3.yaml'}", "--split-column", "split"],
            "uniform-seed0",
        ),
    }
    out = {}
    for key, (args, folder) in runs.items():
        assert main(["evaluate", *args, *QUICK, "--out", str(root / "runs" / folder)]) == 0, key
        out[key] = root / "runs" / folder
    out["root"] = root
    return out


def _submit(runs, out, *extra):
    return main(["submit", *map(str, runs), "--out", str(out), "--author", "A. Tester", "--licence", "MIT", *extra])


def test_submit_on_an_own_split_names_the_flag(photo_runs, capsys):
    # before: the refusal came from validating a temporary folder (".NAME.new-…/NAME/submission.yaml")
    # and asked to edit that file by hand
    subs = photo_runs["root"] / "subs-flag"
    assert _submit([photo_runs["column"]], subs, "--name", "ch") == 2
    err = capsys.readouterr().err
    assert "--custom-split" in err and ".new-" not in err
    assert str(photo_runs["column"]) in err
    assert not (subs / "ch").exists()


def test_seeds_of_two_split_designs_are_refused_with_both(photo_runs, capsys):
    # before: a column split and a splitter split were accepted as seed0 and seed1 of one entry
    subs = photo_runs["root"] / "subs-designs"
    code = _submit([photo_runs["column"], photo_runs["splitter"]], subs, "--name", "ch", "--custom-split")
    assert code == 2
    err = capsys.readouterr().err
    assert "different designs" in err
    assert "column 'split'" in err and "unseen share 0.452" in err
    assert not (subs / "ch").exists()


def test_one_design_is_recorded_and_a_hand_edited_mix_is_refused(photo_runs, capsys):
    subs = photo_runs["root"] / "subs-one"
    assert _submit([photo_runs["splitter"]], subs, "--name", "ch", "--custom-split") == 0
    meta = yaml.safe_load((subs / "ch" / "submission.yaml").read_text())
    design = meta["seeds"]["seed1"]["split_design"]
    assert design["assigned_by"] == "splitter" and design["unseen_share"] == pytest.approx(14 / 31)
    assert design["unit"] == "group" and len(design["manifest_sha256"]) == 64
    assert main(["leaderboard", "validate", str(subs)]) == 0
    capsys.readouterr()
    # a second seed of another design, added by hand, does not validate either
    other = photo_runs["root"] / "subs-other"
    assert _submit([photo_runs["column"]], other, "--name", "ch", "--custom-split") == 0
    import shutil

    shutil.copytree(other / "ch" / "seed0", subs / "ch" / "seed0")
    meta["seeds"]["seed0"] = yaml.safe_load((other / "ch" / "submission.yaml").read_text())["seeds"]["seed0"]
    (subs / "ch" / "submission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    assert main(["leaderboard", "validate", str(subs)]) != 0
    assert "different designs" in capsys.readouterr().err


def test_pairs_and_ranks_of_own_split_entries_say_why_not(photo_runs, capsys):
    # before: `leaderboard pairs` wrote "0 pairs" without a reason, and the tables said
    # "no published predictions" although every entry included them
    from spbench.leaderboard.pairs import unformed_pairs
    from spbench.leaderboard.tables import build_tables
    from spbench.submission.checks import load_submissions

    subs = photo_runs["root"] / "subs-pairs"
    assert _submit([photo_runs["column"]], subs, "--name", "ch", "--custom-split") == 0
    assert _submit([photo_runs["uniform"]], subs, "--name", "uni", "--custom-split") == 0
    meta_path = subs / "ch" / "submission.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["model"]["roles"] = ["cloud"]  # an edge (uniform) and a cloud entry on one own split
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    capsys.readouterr()
    assert main(["leaderboard", "pairs", "--submissions", str(subs)]) == 0
    out = capsys.readouterr().out
    assert "no HGN pair uni+ch: uni is on a custom split (seed0) without its truth" in out and "wrote 0 pairs" in out
    entries = load_submissions(subs)
    assert unformed_pairs(entries) == [
        "no HGN pair uni+ch: uni is on a custom split (seed0) without its truth: a pair is computed from "
        "the published truth (submit with --custom-split --publish-truth)"
    ]
    (table,) = [t for t in build_tables(entries) if t.kind == "main"]
    assert "custom split" in table.rank_rule and "no published predictions" not in table.rank_rule
    site = photo_runs["root"] / "site-pairs"
    assert main(["leaderboard", "build", "--submissions", str(subs), "--out", str(site)]) == 0
    assert "custom split: its truth is not published" in (site / "index.html").read_text()


def test_no_role_and_other_splits_are_reasons_too(photo_runs):
    from spbench.leaderboard.pairs import unformed_pairs
    from spbench.submission.checks import load_submissions

    subs = photo_runs["root"] / "subs-roles"
    assert _submit([photo_runs["uniform"]], subs, "--name", "uni", "--custom-split") == 0
    assert unformed_pairs(load_submissions(subs)) == [
        "no entry declares the role 'cloud' (model.roles in submission.yaml), so no pair has a cloud side"
    ]


def _own_split_pair(photo_runs, name, *extra):
    """uni (edge) and ch (made a cloud entry by hand) on the manifest's own split column."""
    subs = photo_runs["root"] / name
    assert _submit([photo_runs["column"]], subs, "--name", "ch", "--custom-split", *extra) == 0
    assert _submit([photo_runs["uniform"]], subs, "--name", "uni", "--custom-split", *extra) == 0
    meta_path = subs / "ch" / "submission.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["model"]["roles"] = ["cloud"]
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return subs


def test_published_truth_gives_paired_ranks_and_an_hgn_pair(photo_runs, capsys):
    # before: no way to publish a custom split's truth; ranks fell back to disjoint intervals, no pairs
    from spbench.io import file_sha256
    from spbench.leaderboard.tables import build_tables
    from spbench.submission.checks import load_submissions

    subs = _own_split_pair(photo_runs, "subs-truth", "--publish-truth")
    published = subs / "uni" / "seed0" / "truth.csv"
    assert file_sha256(published) == file_sha256(photo_runs["uniform"] / "split" / "truth.csv")
    meta = yaml.safe_load((subs / "uni" / "submission.yaml").read_text())
    assert meta["seeds"]["seed0"]["truth_sha256"] == file_sha256(published)
    entries = load_submissions(subs)
    (table,) = [t for t in build_tables(entries) if t.kind == "main"]
    assert table.rank_rule == "paired bootstrap"
    capsys.readouterr()
    assert main(["leaderboard", "pairs", "--submissions", str(subs)]) == 0
    out = capsys.readouterr().out
    assert "wrote 1 pair " in out and "no HGN pair" not in out
    site = photo_runs["root"] / "site-truth"
    assert main(["leaderboard", "build", "--submissions", str(subs), "--out", str(site)]) == 0
    assert "1 HGN pair " in capsys.readouterr().out
    assert (site / "hgn_pairs.csv").read_text().count("uni+ch") >= 1


def test_a_published_truth_that_is_not_the_scored_one_is_refused(photo_runs, capsys):
    # the attacker's edit: another label in the published truth (and its SHA-256 recorded to match)
    from spbench.io import file_sha256

    subs = _own_split_pair(photo_runs, "subs-tampered", "--publish-truth")
    truth = subs / "uni" / "seed0" / "truth.csv"
    lines = truth.read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if ",test," in line and ",power," in line)
    lines[row] = lines[row].replace(",power,", ",lateral,")
    truth.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["leaderboard", "validate", str(subs)]) != 0
    assert "truth_sha256" in capsys.readouterr().err  # the recorded SHA-256 no longer matches
    meta_path = subs / "uni" / "submission.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["seeds"]["seed0"]["truth_sha256"] = file_sha256(truth)
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    assert main(["leaderboard", "validate", str(subs)]) != 0
    assert "not the truth scores.json was computed on" in capsys.readouterr().err


def test_publish_truth_needs_a_custom_split_run(photo_runs, capsys):
    subs = photo_runs["root"] / "subs-no-custom"
    assert _submit([photo_runs["column"]], subs, "--name", "ch", "--publish-truth") == 2
    assert "--custom-split" in capsys.readouterr().err
