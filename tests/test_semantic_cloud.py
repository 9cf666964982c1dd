"""label-semantics (issue 25): the arithmetic by hand, and the plugin's fit/predict contract
offline, with small randomly initialised stand-ins for both networks (a 1-layer BERT saved
to disk, timm's random EfficientNet-Lite0): no package weights, no download."""

from __future__ import annotations

import numpy as np
import pytest

from spbench.baselines.semantic_cloud import (
    project,
    readable,
    select_by_type_folds,
    semantic_vectors,
    type_label_distributions,
    unit_rows,
)
from spbench.errors import PluginError

# ------------------------------------------------------------------ the arithmetic


def test_semantic_vectors_are_conse_by_hand():
    names = np.eye(3)  # class-name embeddings: the axes
    logits = np.log(np.array([[0.6, 0.3, 0.1], [0.1, 0.1, 0.8]]))
    top2 = semantic_vectors(logits, names, top_k=2)
    # row 0: 0.6 e0 + 0.3 e1, renormalised over the top 2, unit length
    expected = unit_rows(np.array([[0.6, 0.3, 0.0]]))[0]
    np.testing.assert_allclose(top2[0], expected)
    # row 1: the tie at 0.1 keeps one of e0/e1; e2 dominates
    assert top2[1, 2] > 0.99
    np.testing.assert_allclose(np.linalg.norm(semantic_vectors(logits, names, top_k=3), axis=1), 1.0)


def test_type_label_distributions_count_and_smooth():
    q = type_label_distributions(np.array([0, 0, 0, 1]), np.array([1, 1, 0, 2]), 2, 3, smoothing=0.5)
    np.testing.assert_allclose(q[0], np.array([1.5, 2.5, 0.5]) / 4.5)
    np.testing.assert_allclose(q[1], np.array([0.5, 0.5, 1.5]) / 2.5)


def test_projection_answers_through_the_nearest_type_name():
    names = unit_rows(np.array([[1.0, 0.0], [0.0, 1.0]]))
    labels = np.array([[0.9, 0.1], [0.2, 0.8]])
    s = unit_rows(np.array([[0.95, 0.05], [0.1, 0.9]]))
    p = project(s, None, names, labels, tau=0.01)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_allclose(p, labels, atol=1e-6)  # sharp softmax: the nearest name's labels
    flat = project(s, None, names, labels, tau=1e6)  # flat softmax: the mean of the types' labels
    np.testing.assert_allclose(flat, np.tile(labels.mean(axis=0), (2, 1)), atol=1e-5)


def test_leave_types_out_selection_prefers_what_transfers():
    """Semantic vectors that equal their type's name transfer with no map and a sharp softmax;
    the selection, scoring held-out types only, finds that."""
    rng = np.random.default_rng(0)
    n_types, dim = 12, 6
    names = unit_rows(rng.normal(size=(n_types, dim)))
    # two clusters of names with one grasp each: a held-out type's nearest names share its grasp
    names[: n_types // 2] = unit_rows(names[: n_types // 2] * 0.3 + np.eye(dim)[0])
    names[n_types // 2 :] = unit_rows(names[n_types // 2 :] * 0.3 + np.eye(dim)[1])
    type_index = np.repeat(np.arange(n_types), 5)
    labels = (type_index >= n_types // 2).astype(np.int64)
    s = unit_rows(names[type_index] + 0.01 * rng.normal(size=(len(type_index), dim)))
    ridge, tau, table = select_by_type_folds(
        s, type_index, labels, names, 2, ridges=(None, 1000.0), taus=(0.02, 5.0), n_folds=4
    )
    assert tau == 0.02
    assert set(table) == {"None/0.02", "None/5.0", "1000.0/0.02", "1000.0/5.0"}
    assert table[f"{ridge}/{tau}"] == min(table.values())


def test_readable_names():
    assert readable("water_bottle") == "water bottle"
    assert readable(" mug-a ") == "mug a"


# ------------------------------------------------------------------ the plugin, offline


@pytest.fixture(scope="module")
def tiny_text_model(tmp_path_factory):
    """A 1-layer BERT with random weights and a letter vocabulary, saved like a real model folder."""
    transformers = pytest.importorskip("transformers")
    torch = pytest.importorskip("torch")
    folder = tmp_path_factory.mktemp("tiny-text-model")
    letters = "abcdefghijklmnopqrstuvwxyz"
    vocab = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", *letters, *(f"##{c}" for c in letters)]
    (folder / "vocab.txt").write_text("\n".join(vocab) + "\n")
    transformers.BertTokenizerFast(vocab_file=str(folder / "vocab.txt")).save_pretrained(str(folder))
    torch.manual_seed(0)
    config = transformers.BertConfig(
        vocab_size=len(vocab),
        hidden_size=8,
        num_hidden_layers=1,
        num_attention_heads=2,
        intermediate_size=16,
        max_position_embeddings=64,
    )
    transformers.BertModel(config).save_pretrained(str(folder))
    return folder


def _samples(folder, n_per_type, types, grasp_of, *, seed):
    from PIL import Image

    from spbench.plugin import LabelledSamples

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths, objects, labels = [], [], []
    for t in types:
        for i in range(n_per_type):
            path = folder / f"{t}-{i}.png"
            Image.fromarray(rng.integers(0, 256, size=(40, 40, 3), dtype=np.uint8)).save(path)
            paths.append(str(path))
            objects.append(t)
            labels.append(grasp_of[t])
    n = len(paths)
    return LabelledSamples(
        sample_ids=tuple(f"s{i}" for i in range(n)),
        image_paths=tuple(paths),
        focus=np.full((n, 2), 0.5, np.float32),
        labels=np.asarray(labels, np.int64),
        grasp_types=tuple(f"g{c}" for c in labels),
        object_types=tuple(objects),
        input_resolution=(40, 40),
        extra={"vocabulary": {"grasp_types": ["g0", "g1", "g2"]}},
    )


def test_fit_and_predict_contract_offline(tiny_text_model, tmp_path):
    pytest.importorskip("timm")
    pytest.importorskip("torchvision")
    from spbench.baselines.semantic_cloud import LabelSemantics
    from spbench.data.image_cache import load_images
    from spbench.plugin import Batch

    model = LabelSemantics(
        weights="random", text_model=str(tiny_text_model), image_size=32, top_k=5, feature_cache=False
    )
    assert model.metadata.roles == ("cloud",)
    assert "tiny-text-model" in model.metadata.pretraining and model.metadata.pretraining.startswith("none")
    grasp_of = {"mug": 0, "bottle": 0, "pen": 1, "key": 2, "card": 2}
    train = _samples(tmp_path / "train", 3, list(grasp_of), grasp_of, seed=0)
    test = _samples(tmp_path / "test", 2, ["coin"], {"coin": 1}, seed=1)
    batch = Batch(images=load_images(test.image_paths, (40, 40)), focus=test.focus, sample_ids=test.sample_ids)

    before = model.predict(batch)
    np.testing.assert_allclose(before.probs, 1.0 / model.n_classes)

    model.fit(train, train)
    assert model.n_classes == 3  # the run's vocabulary
    assert model.selection["tau"] in (0.02, 0.05, 0.1, 0.2)
    assert set(model.selection["log_loss_by_ridge_tau"]) == {
        f"{r}/{t}" for r in (None, 0.1, 1.0, 10.0) for t in (0.02, 0.05, 0.1, 0.2)
    }
    out = model.predict(batch)
    assert out.probs.shape == (2, 3) and out.probs.dtype == np.float32
    np.testing.assert_allclose(out.probs.sum(axis=1), 1.0, atol=1e-6)
    assert out.features.shape == (2, model.text.dim) and out.features.dtype == np.float32
    # the answer is a mix of the seen types' label distributions: every class they hold is possible
    assert (out.probs > 0).all()
    # predict does not depend on anything but the images: the same batch, the same answer
    np.testing.assert_array_equal(model.predict(batch).probs, out.probs)


def test_a_missing_text_model_folder_says_what_to_pass(tmp_path):
    from spbench.baselines.semantic_cloud import text_model_path

    with pytest.raises(PluginError, match="text_model=.*not a local transformers model folder"):
        text_model_path(tmp_path / "nothing-here")
