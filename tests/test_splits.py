"""The object-aware splitter (docs/protocol.md §2), split files and the hash manifest."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spbench.cli import main
from spbench.errors import InvalidInputError, InvalidVocabularyError, SplitMismatchError
from spbench.splits import (
    MANIFEST_NAME,
    PAPER_UNSEEN_SHARE,
    default_splits_dir,
    label_noise,
    load_split,
    majority_grasps,
    make_split,
    read_manifest,
    save_split,
    split_bytes,
    split_from_column,
    split_from_dict,
    split_hash,
    split_summary,
    split_table,
    val_count,
    verify_manifest,
)
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


def table(types_per_grasp, samples_per_type):
    """Samples table: grasp g (of v1) has ``types_per_grasp[g]`` object types,
    object type j has ``samples_per_type`` (int or callable) samples."""
    rows = []
    j = 0
    for g, n_types in zip(V1.ids, types_per_grasp):
        for _ in range(n_types):
            n = samples_per_type if isinstance(samples_per_type, int) else samples_per_type(j)
            rows += [(f"s{j:03d}-{k:04d}", f"obj{j:03d}", g) for k in range(n)]
            j += 1
    return pd.DataFrame(rows, columns=["sample_id", "object_type", "grasp_type"])


def check_invariants(df, split, unseen_share=PAPER_UNSEEN_SHARE, val_share=0.1):
    """Every docs/protocol.md §2 invariant, checked with plain loops over the input table."""
    grasp_of = dict(zip(df["object_type"], df["grasp_type"]))
    types_of = {}
    for obj, g in grasp_of.items():
        types_of.setdefault(g, set()).add(obj)
    seen, unseen = set(split.seen_object_types), set(split.unseen_object_types)
    assert not seen & unseen
    assert seen | unseen == set(grasp_of)
    for g, objs in types_of.items():
        if len(objs) >= 2:
            assert objs & seen and objs & unseen, g
        else:
            assert objs <= seen, g
    train, val, test = set(split.train_ids), set(split.val_ids), set(split.test_ids)
    assert not (train & val) and not (train & test) and not (val & test)
    obj_of = dict(zip(df["sample_id"], df["object_type"]))
    assert train | val | test == set(obj_of)
    assert {obj_of[s] for s in test} <= unseen
    assert test == {s for s, o in obj_of.items() if o in unseen}
    assert {obj_of[s] for s in train | val} <= seen
    for obj in seen:
        ids = [s for s, o in obj_of.items() if o == obj]
        n_val = sum(s in val for s in ids)
        n = len(ids)
        # independent statement of the rule: nearest integer to 10 %, 1 ≤ val ≤ n-1 when n ≥ 2
        if n < 2:
            assert n_val == 0
        else:
            assert 1 <= n_val <= n - 1
            assert abs(n_val - val_share * n) <= max(0.5, 1 - val_share * n) + 1e-9
    # the total unseen count is the requested share, as far as the per-grasp bounds allow
    lo = sum(1 for objs in types_of.values() if len(objs) >= 2)
    hi = sum(len(objs) - 1 for objs in types_of.values() if len(objs) >= 2)
    target = math.floor(unseen_share * len(grasp_of) + 0.5)
    assert len(unseen) == min(max(target, lo), hi)


def test_val_count_hand_worked():
    assert [val_count(n, 0.1) for n in (0, 1, 2, 5, 9, 10, 14, 15, 24, 25, 100)] == [0, 0, 1, 1, 1, 1, 1, 2, 2, 3, 10]
    assert val_count(3, 0.9) == 2  # always leaves one for training


def test_paper_proportions_62_types():
    # 62 object types over the 13 grasp types (5 × 4 + 7 × 5 + 1 × 7 = 62)
    df = table([4] * 5 + [5] * 7 + [7], 20)
    assert df["object_type"].nunique() == 62
    for seed in range(5):
        split = make_split(df, seed=seed)
        assert (len(split.seen_object_types), len(split.unseen_object_types)) == (34, 28)
        check_invariants(df, split)
        assert len(split.val_ids) == 34 * 2 and len(split.train_ids) == 34 * 18


@settings(max_examples=60, deadline=None)
@given(
    types=st.lists(st.integers(1, 6), min_size=1, max_size=13),
    sizes=st.lists(st.integers(1, 30), min_size=1, max_size=8),
    seed=st.integers(0, 2**31),
    share=st.floats(0.05, 0.95),
)
def test_invariants_property(types, sizes, seed, share):
    df = table(types, lambda j: sizes[j % len(sizes)])
    split = make_split(df, seed=seed, unseen_share=share)
    check_invariants(df, split, unseen_share=share)


def test_deterministic_and_order_independent():
    df = table([3, 4, 5, 2, 1, 6], lambda j: 5 + j % 7)
    a = make_split(df, seed=7)
    b = make_split(df.sample(frac=1.0, random_state=3), seed=7)
    assert a == b and split_hash(a) == split_hash(b)
    assert split_bytes(a) == split_bytes(make_split(df, seed=7))


def test_different_seeds_differ():
    df = table([4] * 5 + [5] * 7 + [7], 20)
    unseen = {make_split(df, seed=s).unseen_object_types for s in range(6)}
    assert len(unseen) == 6
    vals = {make_split(df, seed=s).val_ids for s in range(6)}
    assert len(vals) == 6


def test_per_sample_labels_majority_and_ties():
    # Friction 1 (issue 9): an object type with several grasp labels used to be refused.
    # obj000: tripod ×3, tip_pinch ×1 → tripod; obj001: tip_pinch ×2, tripod ×2 → tie → tripod
    # (index 6 in v1 comes before tip_pinch, 11); obj002/obj003: tip_pinch only.
    rows = [
        ("a0", "obj000", "tripod"),
        ("a1", "obj000", "tripod"),
        ("a2", "obj000", "tripod"),
        ("a3", "obj000", "tip_pinch"),
        ("b0", "obj001", "tip_pinch"),
        ("b1", "obj001", "tip_pinch"),
        ("b2", "obj001", "tripod"),
        ("b3", "obj001", "tripod"),
        ("c0", "obj002", "tip_pinch"),
        ("c1", "obj002", "tip_pinch"),
        ("d0", "obj003", "tip_pinch"),
        ("d1", "obj003", "tip_pinch"),
    ]
    df = pd.DataFrame(rows, columns=["sample_id", "object_type", "grasp_type"])
    split = make_split(df, seed=0, unseen_share=0.5)
    assert dict(split.object_grasp) == {
        "obj000": "tripod",
        "obj001": "tripod",
        "obj002": "tip_pinch",
        "obj003": "tip_pinch",
    }
    assert dict(split.sample_grasp) == {"a3": "tip_pinch", "b0": "tip_pinch", "b1": "tip_pinch"}
    # stratified by majority: each majority grasp has one type on each side
    for g in ("tripod", "tip_pinch"):
        sides = {o in split.unseen_object_types for o, gg in split.object_grasp.items() if gg == g}
        assert sides == {True, False}
    truth = split_table(split).set_index("sample_id")["grasp_type"].to_dict()
    assert truth == dict(zip(df["sample_id"], df["grasp_type"]))
    again = split_from_dict(json.loads(split_bytes(split)))
    assert again == split and dict(again.sample_grasp) == dict(split.sample_grasp)
    assert label_noise(df["object_type"], df["grasp_type"], V1.ids) == pytest.approx(3 / 12)


def test_label_noise_hand_worked():
    assert label_noise(["a", "a", "a", "b"], ["tripod", "tripod", "tip_pinch", "tip_pinch"], V1.ids) == 0.25
    assert label_noise(["a", "a"], ["tip_pinch", "tripod"], V1.ids) == 0.5  # tie: tripod is majority
    assert majority_grasps(["a", "a"], ["tip_pinch", "tripod"], V1.ids) == {"a": "tripod"}
    assert math.isnan(label_noise([], [], V1.ids))


def grouped_table(n_groups=12, types_per_group=3, objects_per_type=3, photos=4, seed=0):
    """Category (group) ⊃ object type ⊃ physical object ⊃ photo; two majority grasps,
    and one photo in five of each type relabelled."""
    rng = np.random.default_rng(seed)
    rows = []
    for g in range(n_groups):
        grasp = ("tripod", "medium_wrap")[g % 2]
        other = ("medium_wrap", "tripod")[g % 2]
        for t in range(types_per_group):
            for o in range(objects_per_type):
                for k in range(photos):
                    label = other if rng.random() < 0.2 else grasp
                    rows.append((f"g{g}t{t}o{o}p{k}", f"cat{g}-t{t}", label, f"cat{g}-t{t}-o{o}", f"cat{g}"))
    return pd.DataFrame(rows, columns=["sample_id", "object_type", "grasp_type", "object_id", "group"])


def test_groups_never_straddle_and_validation_takes_whole_objects():
    # Friction 3 (issue 9): sub-types of one category landed on both sides, and validation
    # photos were drawn at random, so validation objects also appeared in training.
    df = grouped_table()
    for seed in range(5):
        split = make_split(df, seed=seed, unseen_share=0.4, val_share=0.2)
        side = split.side_of()
        by_group = df.assign(side=df["sample_id"].map(side)).groupby("group")["side"].unique()
        for group, sides in by_group.items():
            assert set(sides) <= {"train", "val"} or set(sides) == {"test"}, group
        by_object = df.assign(side=df["sample_id"].map(side)).groupby("object_id")["side"].nunique()
        assert (by_object == 1).all()
        assert len(split.val_ids) > 0
        assert split.params["unit"] == "group" and split.params["validation_by"] == "object_id"
        assert split_table(split)["group"].notna().all()
        assert split_from_dict(json.loads(split_bytes(split))) == split


def test_user_split_column_is_checked_and_frozen(tmp_path):
    df = grouped_table(n_groups=4, types_per_group=2, objects_per_type=2, photos=2)
    side = np.where(
        df["group"].isin(["cat0", "cat1"]), "test", np.where(df["object_id"].str.endswith("o1"), "val", "train")
    )
    split = split_from_column(df.assign(split=side), "split", name="mine/user")
    assert set(split.test_ids) == set(df["sample_id"][side == "test"])
    assert set(split.val_ids) == set(df["sample_id"][side == "val"])
    assert split.unseen_object_types == ("cat0-t0", "cat0-t1", "cat1-t0", "cat1-t1")
    path, digest = save_split(split, tmp_path / "user.json")
    assert load_split(path) == split and digest == split_hash(split)
    bad = side.copy()
    bad[0] = "train"  # a photo of test category cat0 in training
    bad[df["object_id"].eq("cat2-t0-o1").to_numpy().nonzero()[0][0]] = "train"  # object on train and val
    with pytest.raises(InvalidInputError) as err:
        split_from_column(df.assign(split=bad), "split")
    text = str(err.value)
    assert "'cat0'" in text and "test and in train/val" in text and "'cat2-t0-o1'" in text


def test_cli_make_by_group_and_from_a_user_table(tmp_path, capsys):
    df = grouped_table(n_groups=4, types_per_group=2, objects_per_type=2, photos=2)
    csv = tmp_path / "samples.csv"
    df.to_csv(csv, index=False)
    sides = tmp_path / "sides.csv"
    pd.DataFrame({"group": ["cat0", "cat1", "cat2", "cat3"], "split": ["unseen", "seen", "seen", "test"]}).to_csv(
        sides, index=False
    )
    out = tmp_path / "frozen" / "user.json"
    assert main(["splits", "make", str(csv), "--split-table", str(sides), "--seed", "0", "--out", str(out)]) == 0
    split = load_split(out)
    assert {split.object_group[o] for o in split.unseen_object_types} == {"cat0", "cat3"}
    assert split.params["assigned_by"] == "user"
    col = tmp_path / "col.csv"
    df.assign(split=np.where(df["group"] == "cat0", "test", "train")).to_csv(col, index=False)
    assert main(["splits", "make", str(col), "--split-column", "split", "--out", str(tmp_path / "c.json")]) == 0
    assert load_split(tmp_path / "c.json").unseen_object_types == ("cat0-t0", "cat0-t1")
    pd.DataFrame({"group": ["cat0", "cat1"], "split": ["unseen", "seen"]}).to_csv(sides, index=False)
    assert (
        main(
            ["splits", "make", str(csv), "--split-table", str(sides), "--seed", "0", "--out", str(tmp_path / "x.json")]
        )
        == 2
    )
    assert "does not place groups" in capsys.readouterr().err


def test_bad_tables():
    with pytest.raises(InvalidInputError, match="missing column"):
        make_split(pd.DataFrame({"sample_id": ["a"], "object_type": ["x"]}), seed=0)
    df = table([2], 3)
    df.loc[1, "sample_id"] = df.loc[0, "sample_id"]
    with pytest.raises(InvalidInputError, match="duplicate sample ids"):
        make_split(df, seed=0)
    df = table([2], 3)
    df.loc[2, "object_type"] = None
    with pytest.raises(InvalidInputError, match="empty object_type in rows"):
        make_split(df, seed=0)
    df = table([2], 3).assign(grasp_type="fist")
    with pytest.raises(InvalidVocabularyError, match="fist"):
        make_split(df, seed=0)
    with pytest.raises(InvalidInputError, match="unseen_share"):
        make_split(table([2], 3), seed=0, unseen_share=1.5)


def test_round_trip_hash_and_table(tmp_path):
    df = table([3, 4, 2], 11)
    split = make_split(df, seed=3, dataset="toy", dataset_version="1", name="toy/seed3")
    path, digest = save_split(split, tmp_path / "toy" / "seed3.json")
    assert digest == hashlib.sha256(path.read_bytes()).hexdigest() == split_hash(split)
    assert read_manifest(tmp_path / "toy" / MANIFEST_NAME) == {"seed3.json": digest}
    loaded = load_split(path)
    assert loaded == split and loaded.name == "toy/seed3" and loaded.params["unseen_share"] == PAPER_UNSEEN_SHARE
    assert split_from_dict(json.loads(path.read_text())) == split
    truth = split_table(loaded)
    assert list(truth.columns) == ["sample_id", "split", "object_type", "grasp_type"]
    assert truth.groupby("split").size().to_dict() == {
        "train": len(split.train_ids),
        "val": len(split.val_ids),
        "test": len(split.test_ids),
    }
    summary = split_summary(loaded).set_index("grasp_type")
    assert summary.loc["total", "seen_types"] + summary.loc["total", "unseen_types"] == 9
    assert summary.loc["total", ["train", "val", "test"]].sum() == len(df)


def test_tampering_is_detected(tmp_path):
    split = make_split(table([3, 3], 6), seed=0, name="t/seed0")
    path, _ = save_split(split, tmp_path / "seed0.json")
    raw = bytearray(path.read_bytes())
    pos = raw.index(b"obj")
    raw[pos + 3] = ord("9") if raw[pos + 3] != ord("9") else ord("8")  # one byte
    path.write_bytes(bytes(raw))
    with pytest.raises(SplitMismatchError) as err:
        load_split(path)
    assert str(path) in str(err.value) and "does not match" in str(err.value)
    ok, problems = verify_manifest(tmp_path)
    assert not ok and len(problems) == 1 and str(path) in problems[0]


def test_missing_entry_and_missing_manifest(tmp_path):
    split = make_split(table([2, 2], 4), seed=0)
    path, _ = save_split(split, tmp_path / "a.json")
    stray = tmp_path / "b.json"
    stray.write_bytes(split_bytes(split))
    with pytest.raises(SplitMismatchError, match="not listed"):
        load_split(stray)
    _, problems = verify_manifest(tmp_path)
    assert any("b.json" in p and "not listed" in p for p in problems)
    (tmp_path / MANIFEST_NAME).unlink()
    with pytest.raises(SplitMismatchError, match="no MANIFEST.json"):
        load_split(path)
    path.unlink()
    with pytest.raises(SplitMismatchError, match="no such file"):
        load_split(tmp_path / "a.json")


def test_nested_manifest_and_missing_file(tmp_path):
    (tmp_path / MANIFEST_NAME).write_text('{"files": {}, "format": "spbench-split-manifest/1"}\n')
    split = make_split(table([2, 3], 4), seed=1)
    save_split(split, tmp_path / "ds" / "small" / "seed1.json")
    assert list(read_manifest(tmp_path / MANIFEST_NAME)) == ["ds/small/seed1.json"]
    assert load_split("ds/small/seed1", splits_dir=tmp_path) == split
    (tmp_path / "ds" / "small" / "seed1.json").unlink()
    _, problems = verify_manifest(tmp_path)
    assert problems and "missing" in problems[0]


# ------------------------------------------------------------------ frozen GraspSynth splits


def frozen_files():
    root = default_splits_dir()
    if not (root / MANIFEST_NAME).is_file():
        return []
    return sorted(read_manifest(root / MANIFEST_NAME))


def test_frozen_splits_verify_and_cover_every_grasp():
    files = [f for f in frozen_files() if f.startswith("graspsynth-v1/")]
    for size in ("tiny", "small", "full"):
        for seed in range(3):
            assert f"graspsynth-v1/{size}/seed{seed}.json" in files
    ok, problems = verify_manifest(default_splits_dir())
    assert not problems, problems
    assert set(files) <= set(ok)
    unseen_sets = {}
    for key in files:
        split = load_split(default_splits_dir() / key)
        assert split.dataset == "graspsynth-v1" and split.vocabulary == "v1"
        grasps_seen = {split.object_grasp[o] for o in split.seen_object_types}
        grasps_unseen = {split.object_grasp[o] for o in split.unseen_object_types}
        assert grasps_seen == grasps_unseen == set(V1.ids), key
        assert abs(len(split.unseen_object_types) - 28 / 62 * len(split.object_grasp)) <= 1
        unseen_sets.setdefault(split.params["size"], set()).add(split.unseen_object_types)
    # the three seeds of a size differ
    assert all(len(v) == 3 for v in unseen_sets.values())


def test_frozen_splits_match_a_fresh_split():
    from spbench.data.datasets import dataset_info, dataset_sample_table

    df = dataset_sample_table("graspsynth-v1", size="tiny")
    info = dataset_info("graspsynth-v1", size="tiny")
    fresh = make_split(
        df,
        seed=1,
        dataset=info["dataset"],
        dataset_version=info["dataset_version"],
        name="graspsynth-v1/tiny/seed1",
        extra_params={"size": "tiny"},
    )
    assert split_bytes(fresh) == (default_splits_dir() / "graspsynth-v1/tiny/seed1.json").read_bytes()


# ---------------------------------------------------------------------------------- CLI


def test_cli_verify_and_show(capsys):
    assert main(["splits", "verify"]) == 0
    out = capsys.readouterr().out
    assert "graspsynth-v1/small/seed0.json" in out
    path = default_splits_dir() / "graspsynth-v1" / "small" / "seed0.json"
    assert main(["splits", "show", str(path)]) == 0
    out = capsys.readouterr().out
    split = load_split(path)
    assert split_hash(split) in out
    total = next(line for line in out.splitlines() if line.startswith("total")).split()
    assert total[1:] == [
        str(len(split.seen_object_types)),
        str(len(split.unseen_object_types)),
        str(len(split.train_ids)),
        str(len(split.val_ids)),
        str(len(split.test_ids)),
    ]
    assert sum(line.split()[0] in V1.ids for line in out.splitlines() if line.strip()) == 13


def test_cli_make_from_table_and_refuse_overwrite(tmp_path, capsys):
    csv = tmp_path / "samples.csv"
    table([3, 3, 4], 10).to_csv(csv, index=False)
    out = tmp_path / "mine"
    assert main(["splits", "make", str(csv), "--seed", "0", "--seed", "1", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"seed0.json", "seed1.json", MANIFEST_NAME}
    assert main(["splits", "verify", str(out)]) == 0
    assert load_split(out / "seed1.json") == make_split(
        pd.read_csv(csv), seed=1, dataset="samples", name="samples/seed1"
    )
    assert main(["splits", "make", str(csv), "--seed", "0", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    (out / "seed0.json").write_text((out / "seed0.json").read_text().replace("obj", "obk", 1))
    assert main(["splits", "verify", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "seed0.json" in err
    bad = tmp_path / "bad.csv"
    table([2], 2).assign(grasp_type=["tripod", "bogus", "tripod", "tripod"]).to_csv(bad, index=False)
    assert main(["splits", "make", str(bad), "--seed", "0", "--out", str(tmp_path / "b.json")]) == 2
    assert "bogus" in capsys.readouterr().err
    assert not (tmp_path / "b.json").exists()


def test_shares_are_reached_on_average():
    # Independent check of the allocation: over many grasp-size mixes the unseen
    # count per grasp type stays within one of share·n.
    rng = np.random.default_rng(0)
    for _ in range(20):
        types = rng.integers(2, 9, size=13).tolist()
        df = table(types, 3)
        split = make_split(df, seed=int(rng.integers(1000)), unseen_share=0.4)
        for g, n in zip(V1.ids, types):
            k = sum(split.object_grasp[o] == g for o in split.unseen_object_types)
            assert abs(k - 0.4 * n) < 1.0 + 1e-9 or k in (1, n - 1)
