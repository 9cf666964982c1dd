"""The paper's edge classifiers (grasp-vit, grasp-clip, grasp-effnet and their -plus variants).

Tiny configurations (one layer, 32 px, one epoch) on synthetic PNG scenes keep
every test to seconds.  No test needs the network or the EfficientNet weights
package (a random timm state dict stands in for it).
"""

from __future__ import annotations

import json
import math
import socket

import numpy as np
import pytest

torch = pytest.importorskip("torch")
timm = pytest.importorskip("timm")

from spbench.baselines import training  # noqa: E402
from spbench.baselines.paper_head import PaperHead, parameter_counts  # noqa: E402
from spbench.errors import PluginError  # noqa: E402
from spbench.plugin import Batch, LabelledSamples, check_model  # noqa: E402
from spbench.run.registry import load_model  # noqa: E402

K = 13
COLOURS = np.array([[220, 30, 30], [30, 200, 40], [40, 60, 230], [230, 220, 30]], dtype=np.uint8)
TINY_VIT = {"depth": 1, "width": 64, "image_size": 32, "epochs": 1, "batch_size": 8}
TINY_CLIP = {"vision_layers": 1, "vision_width": 64, "image_size": 32, "epochs": 1, "batch_size": 8}
TINY_EFFNET = {"image_size": 32, "epochs": 1, "batch_size": 8}


@pytest.fixture(scope="module")
def lite0_weights(tmp_path_factory):
    """A randomly initialised timm tf_efficientnet_lite0 state dict (stands in for the package's file)."""
    torch.manual_seed(3)
    path = tmp_path_factory.mktemp("weights") / "lite0.pt"
    torch.save(timm.create_model("tf_efficientnet_lite0", pretrained=False).state_dict(), path)
    return path


def tiny_options(name: str, lite0_weights) -> dict:
    if name.startswith("grasp-vit"):
        return dict(TINY_VIT)
    if name.startswith("grasp-clip"):
        pytest.importorskip("open_clip")
        return dict(TINY_CLIP)
    return {**TINY_EFFNET, "weights": str(lite0_weights)}


def _samples(tmp_path, rng, n_per_class, *, tag, size=32, extra=None) -> LabelledSamples:
    """PNG scenes: a grey noisy image with a square whose colour is the class (4 classes)."""
    from PIL import Image

    folder = tmp_path / tag
    folder.mkdir(exist_ok=True)
    ids, paths, focus, labels = [], [], [], []
    for c, colour in enumerate(COLOURS):
        for i in range(n_per_class):
            img = rng.integers(90, 140, size=(size, size, 3), dtype=np.uint8)
            gx, gy = rng.uniform(0.3, 0.7, size=2)
            cx, cy = int(gx * size), int(gy * size)
            img[max(0, cy - 4) : cy + 4, max(0, cx - 4) : cx + 4] = colour
            path = folder / f"{tag}-{c}-{i}.png"
            Image.fromarray(img).save(path)
            ids.append(path.stem)
            paths.append(str(path))
            focus.append((gx, gy))
            labels.append(c)
    return LabelledSamples(
        sample_ids=tuple(ids),
        image_paths=tuple(paths),
        focus=np.asarray(focus, np.float32),
        labels=np.asarray(labels, np.int64),
        grasp_types=tuple(f"g{c}" for c in labels),
        object_types=tuple(f"o{c}" for c in labels),
        extra=extra or {},
    )


def _batch(samples: LabelledSamples) -> Batch:
    from spbench.data.image_cache import load_images

    return Batch(images=load_images(samples.image_paths), focus=samples.focus, sample_ids=samples.sample_ids)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    rng = np.random.default_rng(11)
    root = tmp_path_factory.mktemp("scenes")
    return _samples(root, rng, 4, tag="train"), _samples(root, rng, 2, tag="val")


def _assert_valid(output, n, dim):
    probs = np.asarray(output.probs)
    assert probs.shape == (n, K) and np.isfinite(probs).all() and (probs >= 0).all()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-4)
    assert np.asarray(output.features).shape == (n, dim)


# --------------------------------------------------------------------------- head and recipe


def test_head_is_d_256_k_with_relu_and_dropout():
    head = PaperHead(768, 13, dropout=0.5)
    linears = [m for m in head.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(768, 256), (256, 13)]
    assert sum(isinstance(m, torch.nn.ReLU) for m in head.modules()) == 1
    assert [m.p for m in head.modules() if isinstance(m, torch.nn.Dropout)] == [0.5, 0.5]
    assert parameter_counts(head) == (768 * 256 + 256 + 256 * 13 + 13,) * 2
    z = torch.randn(6, 768)
    head.eval()
    assert torch.equal(head(z), head(z))  # no dropout at evaluation
    head.train()
    torch.manual_seed(0)
    a = head(z)
    assert not torch.equal(a, head(z))  # dropout is active while training
    with pytest.raises(ValueError, match="dropout"):
        PaperHead(8, 3, dropout=1.0)


def test_hue_rotation_keeps_grey_and_turns_red_into_green():
    m = training.hue_matrices(torch.tensor([0.0, 2 * math.pi / 3, 1.234]))
    torch.testing.assert_close(m[0], torch.eye(3))
    torch.testing.assert_close(m[1] @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(m[2] @ torch.tensor([0.4, 0.4, 0.4]), torch.tensor([0.4, 0.4, 0.4]))


def test_augment_without_crop_and_hue_only_flips(rng):
    x = torch.from_numpy(rng.random((16, 3, 8, 8)).astype(np.float32))
    recipe = training.Recipe(crop_min=1.0, hue=0.0, flip=True)
    out = training.augment(x, recipe, torch.Generator().manual_seed(0))
    same = [bool(torch.allclose(out[i], x[i], atol=1e-5)) for i in range(16)]
    flipped = [bool(torch.allclose(out[i], x[i].flip(-1), atol=1e-5)) for i in range(16)]
    assert all(s or f for s, f in zip(same, flipped)) and any(same) and any(flipped)
    plain = training.augment(x, training.Recipe(crop_min=1.0, hue=0.0, flip=False), torch.Generator())
    torch.testing.assert_close(plain, x, atol=1e-5, rtol=0)


def test_recipe_rejects_bad_values():
    with pytest.raises(ValueError, match="crop_min"):
        training.Recipe(crop_min=0.0)
    with pytest.raises(ValueError, match="label_smoothing"):
        training.Recipe(label_smoothing=1.0)


# --------------------------------------------------------------------------- each model


@pytest.mark.parametrize("name", ["grasp-vit", "grasp-clip", "grasp-effnet-plus"])
def test_model_builds_trains_predicts_and_writes_its_curve(name, data, lite0_weights, tmp_path):
    train, val = data
    model = load_model(name, cache=str(tmp_path / "cache"), **tiny_options(name, lite0_weights))
    meta = check_model(model)
    counted = sum(p.numel() for p in model.net.parameters() if p.requires_grad)
    assert meta.parameters == counted == model.parameter_counts["trainable"]
    assert f"{model.parameter_counts['total']} parameters" in meta.description
    assert meta.uses_focus_point == name.endswith("-plus") and meta.device == "auto"
    untrained = model.predict(_batch(val))
    np.testing.assert_allclose(np.asarray(untrained.probs), 1.0 / K, atol=1e-6)  # unfitted: uniform
    model.fit(train, val)
    _assert_valid(model.predict(_batch(val)), len(val), model.feature_dim)
    folder = model.run_dir_
    assert folder.parent.parent == tmp_path / "cache"
    rows = (folder / "curve.csv").read_text().splitlines()
    assert rows[0].startswith("epoch,train_loss,val_accuracy") and len(rows) == 2
    assert (folder / "curve.png").read_bytes()[:4] == b"\x89PNG"
    info = json.loads((folder / "info.json").read_text())
    assert info["model"] == name and info["best_epoch"] == 1


def test_plus_variant_draws_the_star_and_plain_does_not(data):
    _, val = data
    plain = load_model("grasp-vit", **TINY_VIT)
    plus = load_model("grasp-vit-plus", **TINY_VIT)
    batch = _batch(val)
    assert torch.equal(plain._uint8(batch.images, batch.focus), training.stack_uint8(list(batch.images), 32))
    starred = plus._uint8(batch.images, batch.focus)
    assert not torch.equal(starred, plain._uint8(batch.images, batch.focus))
    green = (starred[:, 1].int() - starred[:, 0].int() > 60) & (starred[:, 1].int() - starred[:, 2].int() > 60)
    assert green.flatten(1).any(1).all()  # every image holds green star pixels


def test_without_gaze_the_plus_variant_draws_no_star(data, tmp_path):
    train, val = data
    none = LabelledSamples(**{**train.__dict__, "extra": {"focus": "none"}})
    plus = load_model("grasp-vit-plus", cache=False, **TINY_VIT)
    plus.fit(none, val)
    batch = _batch(val)
    assert torch.equal(plus._uint8(batch.images, batch.focus), training.stack_uint8(list(batch.images), 32))


def test_same_seed_same_weights_other_seed_other_weights(data):
    train, val = data
    a, b, c = (load_model("grasp-vit", cache=False, seed=s, **TINY_VIT) for s in (0, 0, 1))
    for m in (a, b, c):
        m.fit(train, val)
    pa, pb, pc = (np.asarray(m.predict(_batch(val)).probs) for m in (a, b, c))
    np.testing.assert_array_equal(pa, pb)
    assert not np.array_equal(pa, pc)


# --------------------------------------------------------------------------- cache, checkpoints, resume


def _no_training(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("trained although a checkpoint should have been used")

    monkeypatch.setattr(training, "train_classifier", refuse)


def test_repeated_run_hits_the_cache_and_does_not_train(data, tmp_path, monkeypatch):
    train, val = data
    first = load_model("grasp-clip", cache=str(tmp_path), **TINY_CLIP)
    first.fit(train, val)
    expected = np.asarray(first.predict(_batch(val)).probs)
    assert first.cache_hit_ is False
    _no_training(monkeypatch)
    again = load_model("grasp-clip", cache=str(tmp_path), threads=1, **TINY_CLIP)  # threads: not in the key
    again.fit(train, val)
    assert again.cache_hit_ is True
    np.testing.assert_array_equal(np.asarray(again.predict(_batch(val)).probs), expected)
    other = load_model("grasp-clip", cache=str(tmp_path), seed=5, **TINY_CLIP)  # another seed: another entry
    with pytest.raises(AssertionError, match="trained although"):
        other.fit(train, val)


def test_other_training_images_miss_the_cache(data, tmp_path, monkeypatch):
    from spbench.baselines.checkpoints import run_key

    train, val = data
    key = run_key("m", "1", {"a": 1}, 0, train, val)
    assert run_key("m", "1", {"a": 1, "threads": 4}, 0, train, val) == key
    assert run_key("m", "1", {"a": 2}, 0, train, val) != key
    relabelled = LabelledSamples(**{**train.__dict__, "labels": train.labels[::-1].copy()})
    assert run_key("m", "1", {"a": 1}, 0, relabelled, val) != key
    # the same bytes under other paths and ids (the runner's opaque val names) give the same key
    import shutil

    moved = []
    for p in val.image_paths:
        target = tmp_path / f"v{len(moved):06d}.png"
        shutil.copyfile(p, target)
        moved.append(str(target))
    renamed = LabelledSamples(
        **{**val.__dict__, "image_paths": tuple(moved), "sample_ids": tuple(f"v{i:06d}" for i in range(len(moved)))}
    )
    assert run_key("m", "1", {"a": 1}, 0, train, renamed) == key
    from PIL import Image

    Image.fromarray(np.zeros((32, 32, 3), np.uint8)).save(moved[0])
    assert run_key("m", "1", {"a": 1}, 0, train, renamed) != key


def test_save_then_evaluate_the_checkpoint_without_training(data, tmp_path, monkeypatch, lite0_weights):
    train, val = data
    saved = tmp_path / "vit.pt"
    model = load_model("grasp-vit-plus", cache=False, save=str(saved), **TINY_VIT)
    model.fit(train, val)
    expected = np.asarray(model.predict(_batch(val)).probs)
    _no_training(monkeypatch)
    reloaded = load_model("grasp-vit-plus", checkpoint=str(saved))  # architecture options come from the file
    assert reloaded.metadata.parameters == model.metadata.parameters
    reloaded.fit(train, val)
    np.testing.assert_array_equal(np.asarray(reloaded.predict(_batch(val)).probs), expected)
    with pytest.raises(PluginError, match="trained with depth=1"):
        load_model("grasp-vit-plus", checkpoint=str(saved), depth=2)
    with pytest.raises(PluginError, match="a checkpoint of 'grasp-vit-plus'"):
        load_model("grasp-vit", checkpoint=str(saved))
    with pytest.raises(PluginError, match="not found"):
        load_model("grasp-vit", checkpoint=str(tmp_path / "missing.pt"))


def test_an_interrupted_training_resumes_to_the_uninterrupted_result(data, tmp_path):
    train, val = data
    options = {**TINY_VIT, "epochs": 3}
    whole = load_model("grasp-vit", cache=str(tmp_path / "a"), **options)
    whole.fit(train, val)

    class Killed(Exception):
        pass

    def kill_after_one(epoch):
        if epoch == 1:
            raise Killed

    broken = load_model("grasp-vit", cache=str(tmp_path / "b"), **options)
    broken._after_epoch = kill_after_one
    with pytest.raises(Killed):
        broken.fit(train, val)
    assert not list((tmp_path / "b").glob("*/*/model.pt")) and list((tmp_path / "b").glob("*/*/state.pt"))
    resumed = load_model("grasp-vit", cache=str(tmp_path / "b"), **options)
    resumed.fit(train, val)
    assert resumed.resumed_from_ == 1 and whole.resumed_from_ == 0
    assert [r["epoch"] for r in resumed.history_] == [1, 2, 3]
    for (k, a), b in zip(whole.net.state_dict().items(), resumed.net.state_dict().values()):
        assert torch.equal(a, b), k
    assert [r["train_loss"] for r in resumed.history_] == [r["train_loss"] for r in whole.history_]


# --------------------------------------------------------------------------- weights through the real path


def test_vit_loads_a_saved_timm_checkpoint_through_timm(tmp_path):
    torch.manual_seed(9)
    source = timm.create_model(
        "vit_tiny_patch16_224", pretrained=False, img_size=32, depth=1, embed_dim=64, num_heads=1
    )  # with its 1000-class head, as a real checkpoint has
    path = tmp_path / "vit.pt"
    torch.save(source.state_dict(), path)
    model = load_model("grasp-vit", weights=str(path), **TINY_VIT)
    loaded = model.net.backbone.state_dict()
    for k, v in source.state_dict().items():
        if not k.startswith("head."):
            assert torch.equal(loaded[k], v), k
    assert f"weights {path}" in model.metadata.description
    wrong = tmp_path / "wrong.pt"
    torch.save({"something.weight": torch.zeros(2)}, wrong)
    with pytest.raises(PluginError, match="not a timm state dict"):
        load_model("grasp-vit", weights=str(wrong), **TINY_VIT)


def test_clip_loads_a_saved_open_clip_checkpoint_through_open_clip(tmp_path):
    open_clip = pytest.importorskip("open_clip")
    config = {
        "embed_dim": 32,
        "vision_cfg": {"image_size": 32, "layers": 1, "width": 64, "head_width": 64, "patch_size": 16},
        "text_cfg": {"context_length": 8, "vocab_size": 50, "width": 32, "heads": 1, "layers": 1},
    }
    config_file = tmp_path / "spbench-tiny-clip.json"
    config_file.write_text(json.dumps(config))
    open_clip.add_model_config(config_file)
    torch.manual_seed(4)
    source = open_clip.create_model("spbench-tiny-clip", pretrained=None)
    path = tmp_path / "clip.pt"
    torch.save(source.state_dict(), path)
    model = load_model(
        "grasp-clip",
        model="spbench-tiny-clip",
        model_config=str(config_file),
        weights=str(path),
        image_size=32,
        epochs=1,
    )
    loaded = model.net.backbone.state_dict()
    for k, v in source.visual.state_dict().items():
        assert torch.equal(loaded[k], v), k
    assert model.feature_dim == 32


def test_effnet_takes_the_package_path_or_a_timm_state_dict(lite0_weights):
    model = load_model("grasp-effnet", **TINY_EFFNET, weights=str(lite0_weights))
    saved = torch.load(lite0_weights, weights_only=True)
    loaded = model.net.backbone.state_dict()
    assert all(torch.equal(loaded[k], saved[k]) for k in loaded)
    assert all(p.requires_grad for p in model.net.parameters())  # fine-tuned end to end


# --------------------------------------------------------------------------- no network


def test_nothing_reaches_the_network(data, monkeypatch, lite0_weights):
    def blocked(*a, **k):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", blocked)
    monkeypatch.setattr(socket, "create_connection", blocked)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    train, val = data
    for name in ("grasp-vit", "grasp-clip-plus", "grasp-effnet"):
        model = load_model(name, cache=False, **tiny_options(name, lite0_weights))
        model.fit(train, val)
        _assert_valid(model.predict(_batch(val)), len(val), model.feature_dim)
    with pytest.raises(PluginError, match="never downloads"):
        load_model("grasp-clip", weights="openai", **TINY_CLIP)  # an open_clip pretrained tag
    with pytest.raises(PluginError, match="never downloads"):
        load_model("grasp-clip", model="hf-hub:timm/ViT-B-16-SigLIP", **TINY_CLIP)
    with pytest.raises(PluginError, match="never downloads"):
        load_model("grasp-vit", weights="augreg_in21k", **TINY_VIT)


def test_random_init_says_what_is_missing(capsys):
    load_model("grasp-vit", **TINY_VIT)
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "grasp-vit: no -o weights=PATH (a timm vit_tiny_patch16_224 checkpoint) given; starting from "
        "random initialisation"
    ]


@pytest.mark.slow
def test_grasp_vit_plus_evaluates_on_graspsynth_tiny(tmp_path, monkeypatch):
    from spbench.cli import main

    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    opts = [f"{k}={v}" for k, v in TINY_VIT.items()]
    code = main(
        [
            "evaluate",
            "grasp-vit-plus",
            "--dataset",
            "graspsynth-v1",
            "--split",
            "seed0",
            "--size",
            "tiny",
            "--out",
            str(out),
            "--quiet",
            "--latency-samples",
            "3",
            *sum([["-o", o] for o in opts], []),
        ]
    )
    assert code == 0
    assert json.loads((out / "run.json").read_text())["fit_time_s"] > 0
    assert list((tmp_path / "cache" / "paper-models" / "grasp-vit-plus").glob("*/model.pt"))
