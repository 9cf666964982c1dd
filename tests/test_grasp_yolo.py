"""grasp-yolo / grasp-yolo-plus: target selection, score normalisation, training, checkpoints, offline."""

import json
import socket

import numpy as np
import pandas as pd
import pytest

from spbench.baselines.grasp_yolo import class_prior, letterbox, normalised_scores, select_target

# --------------------------------------------------------------------------- target selection (hand-made boxes)


def test_a_point_inside_one_box_selects_it():
    boxes = [[0, 0, 10, 10], [20, 20, 30, 30]]
    assert select_target(boxes, (5, 5)) == 0
    assert select_target(boxes, (25, 22)) == 1
    assert select_target(boxes, (10, 10)) == 0  # edges belong to the box


def test_nested_boxes_select_the_inner_one_whatever_their_order():
    """The inner box is the more specific object under the gaze (the outer one also covers its
    surroundings), so the smallest containing box wins, not the most confident one (index 0)."""
    outer, inner = [0, 0, 100, 100], [40, 40, 60, 60]
    assert select_target([outer, inner], (50, 50)) == 1
    assert select_target([inner, outer], (50, 50)) == 0
    assert select_target([outer, inner], (10, 10)) == 0  # inside the outer box only


def test_a_point_outside_every_box_selects_the_nearest():
    # (13, 14) is 3 px right and 4 px below box 0 (distance 5), 7 left and 6 above box 1 (9.2).
    assert select_target([[0, 0, 10, 10], [20, 20, 30, 30]], (13, 14)) == 0
    # (17, 5): 7 px from box 0's right edge, 3 px from box 1's left edge.
    assert select_target([[0, 0, 10, 10], [20, 0, 30, 10]], (17, 5)) == 1
    # equal distances: the first (most confident) box
    assert select_target([[0, 0, 10, 10], [20, 0, 30, 10]], (15, 5)) == 0


def test_nearest_box_matches_a_brute_force_distance(rng):
    for _ in range(50):
        corners = rng.uniform(0, 100, size=(5, 2, 2))
        boxes = np.concatenate([corners.min(1), corners.max(1)], axis=1)
        point = rng.uniform(-20, 120, size=2)
        # independent: distance to a dense grid of points covering each box
        ts = np.linspace(0, 1, 201)
        dist = []
        for x0, y0, x1, y1 in boxes:
            gx, gy = np.meshgrid(x0 + ts * (x1 - x0), y0 + ts * (y1 - y0))
            dist.append(np.hypot(gx - point[0], gy - point[1]).min())
        inside = [(x0 <= point[0] <= x1) and (y0 <= point[1] <= y1) for x0, y0, x1, y1 in boxes]
        chosen = select_target(boxes, point)
        if any(inside):
            areas = [(b[2] - b[0]) * (b[3] - b[1]) if ok else np.inf for b, ok in zip(boxes, inside)]
            assert chosen == int(np.argmin(areas))
        else:
            assert dist[chosen] <= min(dist) + 0.6  # the grid's resolution


def test_no_boxes_selects_nothing():
    assert select_target(np.zeros((0, 4)), (5, 5)) == -1


def test_scores_are_normalised_to_sum_one():
    np.testing.assert_allclose(normalised_scores([1.0, 3.0]), [0.25, 0.75])
    np.testing.assert_allclose(normalised_scores([0.02, 0.06, 0.02]), [0.2, 0.6, 0.2])
    np.testing.assert_allclose(normalised_scores([-1.0, 2.0]), [0.0, 1.0])
    assert normalised_scores([0.0, 0.0]) is None


def test_class_prior_is_add_one_smoothed_frequency():
    np.testing.assert_allclose(class_prior([0, 0, 1], 3), [3 / 6, 2 / 6, 1 / 6])


def test_letterbox_pads_the_short_side_and_maps_the_gaze():
    img = np.zeros((32, 64, 3), np.uint8)
    img[10, 20] = 255
    out, scale, (left, top) = letterbox(img, 64)
    assert out.shape == (64, 64, 3) and scale == 1.0 and (left, top) == (0, 16)
    assert out[26, 20].tolist() == [255, 255, 255] and out[0, 0].tolist() == [114, 114, 114]
    half, scale, (left, top) = letterbox(np.zeros((64, 64, 3), np.uint8), 32)
    assert half.shape == (32, 32, 3) and scale == 0.5 and (left, top) == (0, 0)


# --------------------------------------------------------------------------- the runner's boxes


def test_runner_gives_seen_type_boxes_to_train_only():
    from spbench.run import fit_data
    from spbench.vocabulary import default_vocabulary

    vocab = default_vocabulary()
    apple = {"object_type": "apple", "grasp_type": "power_sphere", "box": [0.1, 0.2, 0.3, 0.6]}
    pen = {"object_type": "pen", "grasp_type": "writing_tripod", "box": [0.5, 0.5, 0.7, 0.9]}  # unseen type
    hidden = {"object_type": "apple", "grasp_type": "power_sphere", "box": None}
    rows = pd.DataFrame(
        {
            "sample_id": ["a1", "a2", "v1", "p1"],
            "split": ["train", "train", "val", "test"],
            "image": ["a1.png", "a2.png", "v1.png", "p1.png"],
            "gaze_x": 0.5,
            "gaze_y": 0.5,
            "object_type": ["apple", "apple", "apple", "pen"],
            "grasp_type": ["power_sphere", "power_sphere", "power_sphere", "writing_tripod"],
            "objects": [json.dumps([apple, pen]), json.dumps([hidden]), json.dumps([apple]), json.dumps([pen])],
        }
    )
    train, val = fit_data(rows, vocab, "grasp-yolo")
    k = vocab.ids.index("power_sphere")
    assert train["extra"]["yolo_labels"] == [[f"{k} 0.200000 0.400000 0.200000 0.400000"], []]
    assert "yolo_labels" not in val["extra"]
    train, _ = fit_data(rows.drop(columns="objects"), vocab, "grasp-yolo")
    assert "yolo_labels" not in train["extra"]


# --------------------------------------------------------------------------- training on tiny


@pytest.fixture(scope="module")
def offline_ultralytics():
    """ultralytics imported the way the model imports it (offline from the start), or a skip."""
    from spbench.baselines.grasp_yolo import _ultralytics
    from spbench.errors import PluginError

    try:
        return _ultralytics()
    except PluginError:
        pytest.skip("grasp-yolo needs ultralytics")


@pytest.fixture(scope="module")
def tiny(offline_ultralytics):
    """GraspSynth tiny (seed0 split) as the runner hands it to fit, plus its predicted samples."""
    from spbench.data.datasets import load_samples
    from spbench.run import fit_data
    from spbench.run.child import _labelled
    from spbench.vocabulary import default_vocabulary

    samples = load_samples(size="tiny")
    train, val = fit_data(samples, default_vocabulary(), "grasp-yolo")
    test = samples[samples["split"] == "test"].head(12)
    return _labelled(train, None), _labelled(val, None), test


def _images(test):
    from spbench.data.image_cache import load_images

    return load_images(test["image"].tolist(), None), test[["gaze_x", "gaze_y"]].to_numpy(np.float32)


@pytest.fixture(scope="module")
def network_attempts(offline_ultralytics):
    """Every socket connection or name lookup tried while the module's models are built and trained."""
    attempts = []
    with pytest.MonkeyPatch.context() as mp:

        def refuse(*args, **kwargs):
            attempts.append(args)
            raise OSError("network blocked by test_grasp_yolo")

        mp.setattr(socket.socket, "connect", refuse)
        mp.setattr(socket, "getaddrinfo", refuse)
        mp.setattr(socket, "create_connection", refuse)
        yield attempts


@pytest.fixture(scope="module")
def trained(tiny, network_attempts, tmp_path_factory):
    """grasp-yolo-plus trained one short epoch on tiny with the network blocked; its checkpoint cached."""
    from spbench.baselines.grasp_yolo import GraspYoloPlus

    train, val, _ = tiny
    model = GraspYoloPlus(epochs=1, batch=16, imgsz=64, conf=0.0005)  # a 1-epoch detector is unsure
    model.fit(train, val)
    return model


def test_trains_one_epoch_and_predicts_valid_outputs(trained, tiny):
    from spbench.plugin import Batch

    _, _, test = tiny
    images, focus = _images(test)
    out = trained.predict(Batch(images=images, focus=focus, sample_ids=tuple(f"q{i}" for i in range(len(test)))))
    probs = np.asarray(out.probs)
    assert probs.shape == (len(test), 13) and probs.dtype == np.float32
    assert np.all(probs >= 0) and np.allclose(probs.sum(1), 1.0, atol=1e-6)
    expected, no_box = trained.predict_arrays(images, focus)
    np.testing.assert_array_equal(probs, expected)
    assert no_box.dtype == bool and no_box.shape == (len(test),)
    assert set(out.flags) == {"no_box"}
    np.testing.assert_array_equal(out.flags["no_box"], no_box)
    features = np.asarray(out.features)
    assert features.shape == (len(test), 13) and np.all(features[no_box] == 0)
    # the features are the selected box's raw scores: normalised, they are the probabilities
    boxed = ~no_box
    np.testing.assert_allclose(features[boxed] / features[boxed].sum(1, keepdims=True), probs[boxed], atol=1e-6)
    meta = trained.metadata
    assert meta.name == "grasp-yolo-plus" and meta.pretraining == "none" and meta.backbone == "ultralytics yolov8n"
    assert meta.total_parameters == sum(p.numel() for p in trained.net.parameters()) == meta.parameters + 16  # DFL
    assert trained.checkpoint.is_file() and trained.checkpoint.with_suffix(".csv").is_file()
    assert trained.checkpoint.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    history = json.loads(trained.checkpoint.with_suffix(".json").read_text())["history"]
    assert [row["epoch"] for row in history] == [1] and 0 <= history[0]["val_accuracy"] <= 1


def test_no_network_was_tried(trained, network_attempts):
    assert network_attempts == []


def test_saved_checkpoint_reloads_to_identical_predictions(trained, tiny):
    from spbench.baselines.grasp_yolo import GraspYoloPlus

    _, _, test = tiny
    images, focus = _images(test)
    reloaded = GraspYoloPlus(weights=str(trained.checkpoint), conf=0.0005)
    assert reloaded.fitted and reloaded.class_names == trained.class_names
    assert reloaded.metadata.vocabulary == "v1"  # the runner takes it without fit (--no-fit)
    assert reloaded.metadata.pretraining == "none"  # its sidecar says it was trained here from scratch
    assert GraspYoloPlus(weights=str(trained.checkpoint), budget="paper").imgsz == 64  # the trained size
    assert GraspYoloPlus(weights=str(trained.checkpoint), imgsz=96).imgsz == 96
    np.testing.assert_array_equal(reloaded.prior, trained.prior)
    for a, b in zip(trained.predict_arrays(images, focus), reloaded.predict_arrays(images, focus)):
        np.testing.assert_array_equal(a, b)


def test_the_same_run_reuses_the_cached_checkpoint(trained, tiny, monkeypatch):
    from spbench.baselines.grasp_yolo import GraspYoloPlus

    train, val, test = tiny
    again = GraspYoloPlus(epochs=1, batch=16, imgsz=64, conf=0.0005)
    monkeypatch.setattr(again, "_train", lambda *a, **k: pytest.fail("trained again instead of reusing"))
    again.fit(train, val)
    assert again.checkpoint == trained.checkpoint
    images, focus = _images(test)
    np.testing.assert_array_equal(again.predict_arrays(images, focus)[0], trained.predict_arrays(images, focus)[0])
    other = GraspYoloPlus(epochs=1, batch=16, imgsz=64, seed=1)
    assert other._key(train, train.extra["yolo_labels"]) != again._key(train, train.extra["yolo_labels"])


def test_no_box_falls_back_to_the_training_prior_and_flags(trained, tiny):
    _, _, test = tiny
    images, focus = _images(test)
    strict = trained.conf
    try:
        trained.conf = 1.0  # scores must exceed it: no box anywhere
        probs, no_box = trained.predict_arrays(images, focus)
    finally:
        trained.conf = strict
    assert no_box.all()
    expected = class_prior(trained_labels := tiny[0].labels, 13)
    assert len(trained_labels)
    np.testing.assert_allclose(probs, np.tile(expected, (len(test), 1)), rtol=1e-6)


def test_plus_draws_the_star_and_plain_does_not(trained, network_attempts):
    from spbench.baselines.grasp_yolo import GraspYolo

    img = np.zeros((64, 64, 3), np.uint8)
    plain = GraspYolo(imgsz=64)
    assert np.array_equal(plain._view([img], [[0.5, 0.5]])[0], img)
    starred = trained._view([img], [[0.5, 0.5]])[0]
    assert starred[32, 32].tolist() == [0, 255, 0] and starred[0, 0].tolist() == [0, 0, 0]


def test_weights_from_a_saved_random_checkpoint_take_the_real_path(tmp_path, tiny, network_attempts):
    """A random detector saved as ultralytics saves a trained one loads through ``-o weights=``."""
    import torch
    from ultralytics import YOLO
    from ultralytics.nn.tasks import DetectionModel

    from spbench.baselines.grasp_yolo import GraspYolo
    from spbench.vocabulary import default_vocabulary

    torch.manual_seed(3)
    yolo = YOLO("yolov8n.yaml")
    yolo.model = DetectionModel("yolov8n.yaml", nc=13, verbose=False)
    yolo.model.names = dict(enumerate(default_vocabulary().ids))
    path = tmp_path / "random.pt"
    yolo.save(str(path))
    model = GraspYolo(weights=str(path), conf=0.0)
    assert model.fitted and model.class_names == default_vocabulary().ids
    assert model.metadata.pretraining == "unknown (local weights random.pt)"  # not known to be from scratch
    saved = torch.load(path, weights_only=False)["model"].float().state_dict()
    loaded = model.net.state_dict()
    assert saved.keys() == loaded.keys()
    assert all(torch.equal(saved[k], loaded[k]) for k in saved)
    np.testing.assert_allclose(model.prior, np.full(13, 1 / 13))  # no sidecar: uniform prior
    _, _, test = tiny
    probs, no_box = model.predict_arrays(*_images(test))
    assert not no_box.any() and np.allclose(probs.sum(1), 1.0, atol=1e-6)  # conf 0: every image has boxes
    with pytest.raises(Exception, match="not a file"):
        GraspYolo(weights=str(tmp_path / "missing.pt"))


def test_fit_without_boxes_is_a_clear_error(tiny):
    from dataclasses import replace

    from spbench.baselines.grasp_yolo import GraspYolo
    from spbench.errors import PluginError

    train, val, _ = tiny
    bare = replace(train, extra={k: v for k, v in train.extra.items() if k != "yolo_labels"})
    with pytest.raises(PluginError, match="no boxes"):
        GraspYolo(imgsz=64).fit(bare, val)


def test_a_killed_training_resumes_from_its_last_epoch(tiny, monkeypatch, network_attempts, capfd):
    import spbench.io
    from spbench.baselines.grasp_yolo import GraspYolo

    train, val, test = tiny
    real = spbench.io.write_json_atomic

    def killed_after_epoch_one(path, data, **kwargs):
        real(path, data, **kwargs)
        if str(path).endswith("progress.json"):
            raise KeyboardInterrupt("killed")  # as the runner's timeout would, right after epoch 1

    monkeypatch.setattr(spbench.io, "write_json_atomic", killed_after_epoch_one)
    with pytest.raises(KeyboardInterrupt):
        GraspYolo(epochs=2, imgsz=64, seed=5).fit(train, val)
    monkeypatch.setattr(spbench.io, "write_json_atomic", real)
    monkeypatch.delenv("SPBENCH_QUIET", raising=False)
    capfd.readouterr()
    resumed = GraspYolo(epochs=2, imgsz=64, seed=5)
    resumed.fit(train, val)
    err = capfd.readouterr().err
    assert "resuming training" in err and "after epoch 1 of 2" in err
    assert [row["epoch"] for row in resumed.history_] == [1, 2]
    assert resumed.checkpoint.is_file() and not resumed.checkpoint.with_suffix(".work").exists()
    probs, _ = resumed.predict_arrays(*_images(test))
    assert np.allclose(probs.sum(1), 1.0, atol=1e-6)


@pytest.mark.slow
def test_train_once_then_evaluate_with_no_fit_in_the_runner(trained, tmp_path):
    """The documented route: a cached checkpoint evaluated by the runner without training."""
    from spbench.cli import main

    out = tmp_path / "run"
    code = main(
        [
            "evaluate",
            "grasp-yolo-plus",
            "--dataset",
            "graspsynth-v1",
            "--split",
            "seed0",
            "--size",
            "tiny",
            "--out",
            str(out),
            "--quiet",
            "--no-fit",
            "--latency-samples",
            "2",
            "-o",
            f"weights={trained.checkpoint}",
            "-o",
            "conf=0.0005",
        ]
    )
    assert code == 0
    run = json.loads((out / "run.json").read_text())
    assert run["fit_time_s"] == 0 and set(run["flags"]) == {"no_box"}
    predictions = pd.read_parquet(out / "predictions.parquet")
    assert predictions["flag_no_box"].dtype == bool
