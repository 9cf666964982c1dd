"""GraspSynth generation: determinism, labels, gaze, boxes, resume, CLI contract."""

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("PIL")

from PIL import Image

from spbench.cli import main
from spbench.data.catalogue import load_catalogue
from spbench.data.graspsynth import (
    GENERATOR_VERSION,
    GenerationConfig,
    cache_dir,
    ensure_generated,
    generate,
    load_metadata,
    sample_id,
)
from spbench.data.scenes import boxes_from_instance, sample_gaze
from spbench.errors import InvalidInputError, OutputExistsError


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("gs") / "tiny"
    generate(out, GenerationConfig(size="tiny", seed=0), workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def tiny_frame(tiny):
    return load_metadata(tiny)


def _hashes(directory, frame):
    return [hashlib.sha256((directory / rel).read_bytes()).hexdigest() for rel in frame["image"]]


def test_contract_columns_and_ids(tiny, tiny_frame):
    cat = load_catalogue()
    f = tiny_frame
    for col in (
        "sample_id",
        "image",
        "object_type",
        "grasp_type",
        "gaze_x",
        "gaze_y",
        "depth",
        "mask",
        "box_x0",
        "box_y0",
        "box_x1",
        "box_y1",
        "objects",
        "shape_family",
        "size_max_cm",
        "off_target_gaze",
    ):
        assert col in f.columns, col
    assert len(f) == 3 * len(cat)
    expected = [f"gs1-{o.name}-{i:04d}" for o in cat.object_types for i in range(3)]
    assert list(f["sample_id"]) == expected
    assert sample_id("coin", 7) == "gs1-coin-0007"
    assert (f["generator_version"] == GENERATOR_VERSION).all()
    grasp_of = {o.name: o.grasp_type for o in cat.object_types}
    assert (f["grasp_type"] == f["object_type"].map(grasp_of)).all()
    for rel in f["image"].tolist() + f["depth"].tolist() + f["mask"].tolist():
        assert not rel.startswith("/") and (tiny / rel).is_file()
    meta = json.loads((tiny / "dataset.json").read_text())
    assert meta["n_samples"] == len(f) and meta["generator_version"] == GENERATOR_VERSION


def test_same_seed_same_samples_any_worker_count(tmp_path, tiny, tiny_frame):
    out = tmp_path / "again"
    generate(out, GenerationConfig(size="tiny", seed=0), workers=2, progress=False)
    again = load_metadata(out)
    pd.testing.assert_frame_equal(again, tiny_frame)
    assert _hashes(out, again) == _hashes(tiny, tiny_frame) == list(tiny_frame["image_sha256"])


def test_other_seed_differs(tmp_path, tiny_frame):
    out = tmp_path / "s1"
    generate(out, GenerationConfig(size="tiny", seed=1, per_type=1), workers=1, progress=False)
    other = load_metadata(out)
    assert list(other["sample_id"]) == list(tiny_frame["sample_id"][::3])
    assert not np.allclose(other["gaze_x"], tiny_frame["gaze_x"][::3].to_numpy())


def test_gaze_inside_image_and_target_mask(tiny, tiny_frame):
    f = tiny_frame
    assert f["gaze_x"].between(0, 1).all() and f["gaze_y"].between(0, 1).all()
    for row in f.itertuples():
        mask = np.asarray(Image.open(tiny / row.mask)) > 0
        h, w = mask.shape
        on = mask[int(row.gaze_y * h), int(row.gaze_x * w)]
        assert on != row.off_target_gaze, row.sample_id
        # the target box is the mask's bounding box
        rows, cols = np.nonzero(mask)
        assert row.box_x0 == pytest.approx(cols.min() / w) and row.box_y1 == pytest.approx((rows.max() + 1) / h)
        objs = json.loads(row.objects)
        assert objs[0]["role"] == "target" and objs[0]["object_type"] == row.object_type
        assert len(objs) == row.n_distractors + 1 <= 4


def test_off_target_share_follows_config():
    rng = np.random.default_rng(0)
    mask = np.zeros((40, 40), bool)
    mask[10:20, 15:30] = True
    on = [sample_gaze(mask, 50.0, rng, off_target=False) for _ in range(300)]
    off = [sample_gaze(mask, 50.0, rng, off_target=True) for _ in range(300)]
    assert all(mask[int(y * 40), int(x * 40)] for x, y in on)
    assert not any(mask[int(y * 40), int(x * 40)] for x, y in off)


def test_off_target_share_in_generation(tmp_path):
    out = tmp_path / "all_off"
    generate(out, GenerationConfig(size="tiny", per_type=1, off_target_share=1.0), workers=1, progress=False)
    f = load_metadata(out)
    assert f["off_target_gaze"].all()


def test_boxes_from_instance_hand_worked():
    inst = np.zeros((10, 20), np.int16)
    inst[2:5, 3:8] = 1
    inst[9, 19] = 2
    boxes = boxes_from_instance(inst, 3)
    assert boxes[0] == pytest.approx((3 / 20, 2 / 10, 8 / 20, 5 / 10))
    assert boxes[1] == pytest.approx((19 / 20, 9 / 10, 1.0, 1.0))
    assert boxes[2] is None


def test_depth_is_metric(tiny, tiny_frame):
    row = tiny_frame.iloc[0]
    depth = np.asarray(Image.open(tiny / row["depth"])).astype(float) / 1000.0
    mask = np.asarray(Image.open(tiny / row["mask"])) > 0
    # the camera sits 0.3-0.6 m from a point at mid-height of the target
    assert 0.15 < np.median(depth[mask]) < 0.75


def test_resume_skips_done_chunks_and_rerenders_broken(tmp_path, monkeypatch):
    import spbench.data.graspsynth as gs

    out = tmp_path / "resume"
    cfg = GenerationConfig(size="tiny", per_type=2)
    generate(out, cfg, workers=1, progress=False)
    before = load_metadata(out)
    # simulate an interruption: final table gone, one chunk's images corrupted
    (out / "metadata.parquet").unlink()
    victim = out / before["image"].iloc[5]
    victim.write_bytes(b"broken")
    calls = []
    real = gs._chunk_job
    monkeypatch.setattr(gs, "_chunk_job", lambda args: calls.append(len(args[1])) or real(args))
    generate(out, cfg, workers=1, progress=False)
    after = load_metadata(out)
    pd.testing.assert_frame_equal(after, before)
    assert len(calls) == 1  # only the chunk holding the corrupted image was rendered again
    assert hashlib.sha256(victim.read_bytes()).hexdigest() == before["image_sha256"].iloc[5]


def test_refuses_other_settings(tmp_path):
    out = tmp_path / "x"
    generate(out, GenerationConfig(size="tiny", per_type=1), workers=1, progress=False)
    with pytest.raises(OutputExistsError, match="other settings"):
        generate(out, GenerationConfig(size="tiny", per_type=1, seed=3), workers=1, progress=False)


def test_bad_config():
    with pytest.raises(InvalidInputError, match="size"):
        GenerationConfig(size="huge")
    with pytest.raises(InvalidInputError, match="appearance"):
        GenerationConfig(appearance="fancy")


def test_random_appearance_changes_colours_not_labels(tmp_path, tiny_frame):
    out = tmp_path / "rnd"
    generate(out, GenerationConfig(size="tiny", appearance="random", per_type=1), workers=1, progress=False)
    f = load_metadata(out)
    assert (f["appearance"] == "random").all()
    assert list(f["grasp_type"]) == list(tiny_frame["grasp_type"][::3])
    assert cache_dir("tiny", 0, "random") != cache_dir("tiny", 0, "fixed")


def test_cache_dir_and_ensure_generated(tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    assert cache_dir("small", 2) == tmp_path / "cache" / "graspsynth-v1" / "small-seed2"
    import spbench.data.graspsynth as gs

    monkeypatch.setitem(gs.SIZES, "tiny", gs.SizeSpec(1, 32))
    path = ensure_generated("tiny", seed=0, workers=1, progress=False)
    assert path == cache_dir("tiny", 0) and (path / "metadata.parquet").is_file()
    assert ensure_generated("tiny", seed=0, workers=1, progress=False) == path


def test_cli_generate_contract(tmp_path, capsys):
    out = tmp_path / "cli"
    assert (
        main(
            ["data", "generate", "--size", "tiny", "--seed", "0", "--out", str(out), "--workers", "1", "--no-progress"]
        )
        == 0
    )
    f = pd.read_parquet(out / "metadata.parquet")
    assert {"sample_id", "image", "object_type", "grasp_type", "gaze_x", "gaze_y"} <= set(f.columns)
    assert main(["data", "show", "--dir", str(out)]) == 0
    assert "large_diameter" in capsys.readouterr().out


def test_cli_show_missing_dir_is_one_error(tmp_path, capsys):
    assert main(["data", "show", "--dir", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "spbench data generate" in err


def test_attribute_corpus_has_no_grasp_labels(tmp_path):
    from spbench.data.attributes import auxiliary_types, corpus_types, generate_attribute_corpus

    cat = load_catalogue()
    types = corpus_types(n_types=40, seed=0)
    assert len(types) == 40 + len(cat) and len(set(types.names)) == len(types.names)
    assert all(o.grasp_type == "" for o in types.object_types)
    assert auxiliary_types(10, seed=0) == auxiliary_types(10, seed=0)
    out = generate_attribute_corpus(
        tmp_path / "attr",
        n_types=9,
        per_type=1,
        resolution=32,
        include_benchmark_types=False,
        workers=1,
        progress=False,
    )
    f = pd.read_parquet(out / "metadata.parquet")
    assert len(f) == 9 and "grasp_type" not in f.columns
    assert "grasp" not in " ".join(f["objects"]) and f["size_max_cm"].gt(0).all()
    assert all((out / rel).is_file() for rel in f["image"])


def test_reused_world_renders_like_an_empty_world():
    """The renderer keeps table, floor and grid between scenes; the result must equal a fresh world's."""
    from spbench.data.graspsynth import sample_rng
    from spbench.data.render import Renderer
    from spbench.data.scenes import sample_scene

    cat = load_catalogue()
    cfg = GenerationConfig(size="tiny", resolution=48)
    scenes = [sample_scene(cat, o, cfg, sample_rng(cfg, o.name, 0)).scene for o in cat.object_types[:7]]
    with Renderer(reuse=False) as fresh, Renderer(reuse=True, reset_every=3) as reused:
        for scene in scenes + scenes[::-1]:
            a, b = fresh.render(scene), reused.render(scene)
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.instance, b.instance)
            assert np.array_equal(a.depth, b.depth)
            assert (b.instance == 1).any()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_gray_png_round_trip(dtype):
    import io

    from spbench.data.graspsynth import encode_gray_png

    rng = np.random.default_rng(3)
    for shape in [(1, 1), (5, 9), (31, 17)]:
        a = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
        with Image.open(io.BytesIO(encode_gray_png(a))) as img:
            back = np.asarray(img)
        assert back.shape == a.shape and np.array_equal(back.astype(np.int64), a.astype(np.int64))
    with pytest.raises(ValueError, match="2-D"):
        encode_gray_png(np.zeros((2, 2, 3), np.uint8))
