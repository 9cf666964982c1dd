"""grasp-llava: answer parsing, name log-likelihoods, the plugin on a tiny random LLaVA, the LoRA recipe.

Everything runs offline on a tiny LLaVA built by ``spbench.baselines.llava.tiny`` and saved
to a temporary directory, loaded through the same ``-o model=DIR`` path a real
checkpoint takes.
"""

from __future__ import annotations

import json
import socket

import numpy as np
import pytest

from spbench.baselines.llava.answers import class_probs, normalise, parse_answer, phrases
from spbench.errors import InvalidInputError, PluginError
from spbench.plugin import Batch
from spbench.vocabulary import GraspType, Vocabulary, default_vocabulary

V1 = default_vocabulary()


# --------------------------------------------------------------------------- answer parsing (no torch)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("Tripod", "tripod"),
        ("TIP PINCH.", "tip_pinch"),
        ("tip_pinch", "tip_pinch"),
        ("  Power-sphere!  ", "power_sphere"),
        ("The lateral tripod grasp would suit it.", "lateral_tripod"),  # not 'tripod': the longer phrase wins
        ("Lateral pinch", "lateral_pinch"),
        ("key pinch", "lateral_pinch"),  # synonym of Feix 16 (not 'pinch' = tip pinch)
        ("a pincer grasp", "tip_pinch"),  # synonym of Feix 24
        ("Pen grip", "writing_tripod"),  # synonym of Feix 20
        ("Lateral", "lateral_pinch"),  # the Feix taxonomy's own name of 16
        ("Feix 24", "tip_pinch"),
        ("feix no. 22", "parallel_extension"),
        ("#20", "writing_tripod"),
        ("11", "power_sphere"),
        ("The object is a mug, 9.5 cm tall. The suitable grasp type is Medium wrap.", "medium_wrap"),
    ],
)
def test_answers_map_onto_the_vocabulary(text, expected):
    answer = parse_answer(text, V1)
    assert answer.parsed and V1.ids[answer.index] == expected, (text, answer)


@pytest.mark.parametrize(
    "text, how",
    [
        ("banana", "none"),
        ("", "none"),
        ("It is about 5.0 cm long", "none"),  # numbers in a sentence are not Feix numbers
        ("Feix 4", "outside"),  # a Feix grasp outside v1
        ("Palmar pinch", "outside"),  # Feix 9: not 'pinch' (= tip pinch)
        ("a tripod variation", "outside"),  # Feix 21: not 'tripod'
        ("tripod or tip pinch", "ambiguous"),
        ("feix 14 or feix 24", "ambiguous"),
    ],
)
def test_unparseable_answers_are_none(text, how):
    answer = parse_answer(text, V1)
    assert answer.index is None and answer.how == how and not answer.parsed


def test_a_phrase_two_classes_claim_names_neither():
    vocab = Vocabulary("two", (GraspType("tip", "Pinch", 24), GraspType("key", "Pinch", 16)))
    assert "pinch" not in phrases(vocab)
    assert parse_answer("pinch", vocab).index is None
    assert parse_answer("key grip", vocab).index == 1 and parse_answer("tip_pinch", vocab).index == 0
    assert normalise("Index-Finger_Extension!") == "index finger extension"


def test_class_probs_hand_worked():
    probs = class_probs(
        np.array([[np.log(0.5), np.log(0.25), np.log(0.25)], [0.0, np.log(2.0), -np.inf], [-1000.0, -1001.0, -1000.0]])
    )
    np.testing.assert_allclose(probs[0], [0.5, 0.25, 0.25])
    np.testing.assert_allclose(probs[1], [1 / 3, 2 / 3, 0.0])
    e = np.exp([0.0, -1.0, 0.0])
    np.testing.assert_allclose(probs[2], e / e.sum())  # shift-invariant: no underflow at -1000
    np.testing.assert_allclose(probs.sum(axis=1), 1.0)


# --------------------------------------------------------------------------- the plugin on the tiny model


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory):
    """The tiny model directory; torch runs on one thread meanwhile (tiny ops on shared cores are
    far faster so), restored afterwards."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("transformers")
    from spbench.baselines.llava.tiny import build_tiny_llava

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield build_tiny_llava(tmp_path_factory.mktemp("llava") / "tiny-llava")
    torch.set_num_threads(threads)


@pytest.fixture
def offline(monkeypatch):
    """HF_HUB_OFFLINE and a socket that refuses every connection: any download attempt fails loudly."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TRANSFORMERS_OFFLINE", "1")

    def refuse(*args, **kwargs):
        raise AssertionError(f"network access attempted: {args}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)


@pytest.fixture(scope="module")
def plus(tiny_dir):
    from spbench.baselines.llava.model import GraspLLaVAPlus

    return GraspLLaVAPlus(model=str(tiny_dir), batch_size=2)


def _batch(n=3, h=24, w=30, seed=0):
    rng = np.random.default_rng(seed)
    return Batch(
        images=rng.integers(0, 256, (n, h, w, 3), dtype=np.uint8),
        focus=rng.uniform(0.2, 0.8, (n, 2)).astype(np.float32),
        sample_ids=tuple(f"q{i}" for i in range(n)),
    )


def test_name_log_likelihoods_match_a_full_forward_pass(plus):
    """The cached continuation equals scoring prompt + name in one plain forward pass, per class."""
    import torch

    batch = _batch(2)
    said = plus.answer(batch)
    inputs = plus._inputs(plus.images(batch))
    n_prompt = inputs["input_ids"].shape[1]
    for k, tokens in enumerate(plus.name_tokens):
        ids = torch.cat([inputs["input_ids"], torch.tensor([tokens] * 2)], dim=1)
        with torch.no_grad():
            logp = (
                plus.net(input_ids=ids, attention_mask=torch.ones_like(ids), pixel_values=inputs["pixel_values"])
                .logits.double()
                .log_softmax(-1)
            )
        expected = sum(logp[:, n_prompt - 1 + i, t] for i, t in enumerate(tokens)).numpy()
        np.testing.assert_allclose(said["loglik"][:, k], expected, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(said["probs"], class_probs(said["loglik"]))
    np.testing.assert_allclose(said["probs"].sum(axis=1), 1.0)
    assert [len(t) > 1 for t in plus.name_tokens].count(True) > 0  # multi-token names are exercised


def test_output_is_valid_and_batch_independent(plus):
    batch = _batch(3)
    out = plus.predict(batch)
    probs = np.asarray(out.probs)
    assert probs.shape == (3, 13) and probs.dtype == np.float32 and (probs >= 0).all()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-6)
    assert np.asarray(out.features).shape == (3, 32)
    singles = [
        Batch(images=batch.images[i : i + 1], focus=batch.focus[i : i + 1], sample_ids=batch.sample_ids[i : i + 1])
        for i in range(3)
    ]
    one = np.concatenate([np.asarray(plus.predict(b).probs) for b in singles])
    np.testing.assert_allclose(one, probs, atol=1e-5)


def test_unparsed_answers_keep_logit_probs_and_are_flagged(plus, monkeypatch):
    batch = _batch(3)
    reference = plus.answer(batch)
    monkeypatch.setattr(plus, "batch_size", 3)
    monkeypatch.setattr(plus, "generate", lambda inputs: ["banana", "Tripod", "tripod or tip pinch"])
    said = plus.answer(batch)
    np.testing.assert_array_equal(said["flags"]["unparsed"], [True, False, True])
    np.testing.assert_allclose(said["probs"], reference["probs"], atol=1e-6)  # the logits decide the probabilities
    tripod = V1.index("tripod")
    assert said["flags"]["answer_differs"].tolist() == [False, bool(said["probs"][1].argmax() != tripod), False]
    out = plus.predict(batch)
    np.testing.assert_array_equal(out.flags["unparsed"], [True, False, True])
    assert set(out.flags) == {"unparsed", "answer_differs"}


def test_plus_draws_the_star_and_both_pad_to_a_square(plus, tiny_dir):
    from spbench.baselines.llava.model import GraspLLaVA
    from spbench.data.focus import draw_focus

    plain = GraspLLaVA(model=str(tiny_dir))
    batch = _batch(1, h=20, w=40)
    seen_plain, seen_plus = plain.images(batch)[0], plus.images(batch)[0]
    assert seen_plain.shape == seen_plus.shape == (40, 40, 3)
    np.testing.assert_array_equal(seen_plain[10:30], batch.images[0])  # centred, untouched
    np.testing.assert_array_equal(seen_plus[10:30], draw_focus(batch.images[0], tuple(batch.focus[0])))
    assert (seen_plain[:10] == np.array(plain.fill, np.uint8)).all()
    assert not plain.metadata.uses_focus_point and plus.metadata.uses_focus_point
    assert plus.metadata.roles == ("cloud",) and plus.metadata.parameters == sum(
        p.numel() for p in plus.net.parameters()
    )


def test_the_run_vocabulary_sets_the_classes(tiny_dir, tmp_path):
    from spbench.baselines.llava.model import GraspLLaVA

    path = tmp_path / "three.json"
    path.write_text(
        json.dumps(
            {
                "name": "three",
                "grasp_types": [
                    {"id": "power", "display_name": "Power sphere", "feix": 11},
                    {"id": "pinch", "display_name": "Tip pinch", "feix": 24},
                    {"id": "pen", "display_name": "Writing tripod", "feix": 20},
                ],
            }
        )
    )
    model = GraspLLaVA(model=str(tiny_dir), vocabulary=str(path))
    said = model.answer(_batch(2))
    assert said["probs"].shape == (2, 3) and model.metadata.vocabulary == str(path)
    assert len(model.name_tokens) == 3
    assert parse_answer("pen grip", model.vocab).index == 2 and parse_answer("key pinch", model.vocab).index is None


def test_missing_or_remote_model_is_a_one_line_error(tmp_path, offline):
    from spbench.baselines.llava.model import GraspLLaVA

    for model, match in (
        (None, "needs a local LLaVA model directory"),
        ("llava-hf/llava-1.5-7b-hf", "not a local directory and nothing is fetched"),
        (str(tmp_path), "has no config.json"),
    ):
        with pytest.raises(PluginError, match=match) as err:
            GraspLLaVA(model=model)
        assert "\n" not in str(err.value)
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(PluginError, match="cannot load a LLaVA model"):
        GraspLLaVA(model=str(tmp_path))


def test_registry_check_and_evaluate_on_tiny_dataset(tiny_dir, tmp_path, offline):
    """Through the registry and `spbench evaluate` on GraspSynth tiny, like a real checkpoint."""
    import pandas as pd

    from spbench.api import check_model as check_plugin
    from spbench.cli import main
    from spbench.vocabulary import default_vocabulary

    summary = check_plugin("grasp-llava", options={"model": str(tiny_dir)})
    assert summary["batch_independent"] and summary["features"] == 32 and not summary["trainable"]
    out = tmp_path / "run"
    code = main(
        [
            "evaluate",
            "grasp-llava-plus",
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
            "2",
            "--bootstrap",
            "10",
            "--no-figures",
            "--calibrators",
            "temperature",
            "-o",
            f"model={tiny_dir}",
            "-o",
            "threads=1",
        ]
    )
    assert code == 0
    preds = next(p for p in out.rglob("predictions.*") if p.suffix in (".csv", ".parquet"))
    frame = pd.read_parquet(preds) if preds.suffix == ".parquet" else pd.read_csv(preds)
    probs = frame[list(default_vocabulary().ids)].to_numpy()
    assert len(frame) > 10 and np.isfinite(probs).all()
    assert frame["flag_unparsed"].dtype == bool and "flag_answer_differs" in frame.columns
    counts = json.loads((out / "run.json").read_text())["flags"]
    assert counts["unparsed"] == int(frame["flag_unparsed"].sum())
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-4)
    scores = json.loads((out / "scores" / "scores.json").read_text())
    assert 0.0 <= scores["semantic_projection_accuracy"]["estimate"] <= 1.0


# --------------------------------------------------------------------------- LoRA recipe


@pytest.fixture
def export(tmp_path):
    """A hand-made `spbench data export llava` folder: six conversations, small PNGs, focus drawn."""
    from PIL import Image

    from spbench.data.export import TRAIN_QUESTION

    rng = np.random.default_rng(3)
    root = tmp_path / "export"
    (root / "images").mkdir(parents=True)
    records = []
    for i, name in enumerate(["Tripod", "Tip pinch", "Medium wrap", "Power sphere", "Lateral pinch", "Tripod"]):
        Image.fromarray(rng.integers(0, 256, (24, 30, 3), dtype=np.uint8)).save(root / "images" / f"s{i}.png")
        records.append(
            {
                "id": f"s{i}",
                "image": f"images/s{i}.png",
                "conversations": [
                    {"from": "human", "value": f"<image>\n{TRAIN_QUESTION}"},
                    {"from": "gpt", "value": f"The object is small. The suitable grasp type is {name}."},
                ],
            }
        )
    (root / "conversations.json").write_text(json.dumps(records))
    (root / "export.json").write_text(json.dumps({"format": "llava", "focus": True, "n_samples": 6}))
    return root


def _config(export, tiny_dir, out, **kw):
    from spbench.baselines.llava.finetune import FinetuneConfig

    return FinetuneConfig(
        data=str(export),
        model=str(tiny_dir),
        out=str(out),
        lora_r=4,
        lora_alpha=8,
        batch_size=2,
        micro_batch_size=1,
        learning_rate=5e-2,
        projector_learning_rate=5e-2,
        warmup_ratio=0.0,
        save_every=1,
        **kw,
    )


def test_finetune_command_errors_are_one_line(tiny_dir, export, tmp_path, capsys):
    from spbench.baselines.llava.finetune import main

    assert main(["--data", str(tmp_path / "nowhere"), "--model", str(tiny_dir), "--out", str(tmp_path / "a")]) == 1
    assert (
        main(
            [
                "--data",
                str(export),
                "--model",
                str(tiny_dir),
                "--out",
                str(tmp_path / "a"),
                "--batch-size",
                "3",
                "--micro-batch-size",
                "2",
            ]
        )
        == 1
    )
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 2 and "spbench data export llava" in errors[0] and "multiple of" in errors[1]


def test_labels_mask_the_prompt_and_padding(tiny_dir, export):
    from transformers import AutoProcessor

    from spbench.baselines.llava.finetune import IGNORE, ConversationEncoder, collate, load_conversations

    processor = AutoProcessor.from_pretrained(tiny_dir, local_files_only=True)
    root, records = load_conversations(export)
    enc = ConversationEncoder(processor, max_length=1024, pad_square=True)
    examples = [enc(r, root) for r in records[:2]]
    answer = processor.tokenizer.decode([t for t in examples[0]["labels"].tolist() if t != IGNORE])
    assert answer.strip() == "The object is small. The suitable grasp type is Tripod." + processor.tokenizer.eos_token
    batch = collate(examples, processor.tokenizer.pad_token_id)
    assert ((batch["labels"] == IGNORE) | (batch["attention_mask"] == 1)).all()
    image_id = processor.tokenizer.convert_tokens_to_ids("<image>")
    assert (batch["labels"][batch["input_ids"] == image_id] == IGNORE).all()


@pytest.mark.parametrize("checkpointing", [False, True])
def test_one_lora_step_changes_only_adapter_weights_and_reloads(tiny_dir, export, tmp_path, offline, checkpointing):
    import torch
    from peft import PeftModel
    from safetensors.torch import load_file
    from transformers import LlavaForConditionalGeneration

    from spbench.baselines.llava.finetune import finetune
    from spbench.baselines.llava.model import GraspLLaVAPlus

    base = LlavaForConditionalGeneration.from_pretrained(tiny_dir, local_files_only=True)
    before = {k: v.clone() for k, v in base.state_dict().items()}
    out = finetune(
        _config(export, tiny_dir, tmp_path / "adapter", max_steps=1, gradient_checkpointing=checkpointing),
        progress=False,
    )
    saved = load_file(str(out / "adapter_model.safetensors"))
    assert saved and all("lora_" in k or "multi_modal_projector" in k for k in saved)
    assert not any("vision_tower" in k for k in saved)  # the CLIP tower stays frozen
    reloaded = PeftModel.from_pretrained(
        LlavaForConditionalGeneration.from_pretrained(tiny_dir, local_files_only=True), str(out), local_files_only=True
    )
    changed = {n for n, p in reloaded.named_parameters() if "lora_B" in n and p.abs().sum() > 0}
    assert changed and all("language_model" in n for n in changed)  # LoRA B starts at 0: the step moved it
    merged = reloaded.merge_and_unload().state_dict()
    differs = {k for k in before if not torch.equal(before[k], merged[k])}
    assert differs and all("language_model" in k or "multi_modal_projector" in k for k in differs)
    assert not any("vision_tower" in k or "embed_tokens" in k for k in differs)
    assert json.loads((out / "spbench_finetune.json").read_text())["focus"] is True
    plain = GraspLLaVAPlus(model=str(tiny_dir)).answer(_batch(2))["loglik"]
    tuned = GraspLLaVAPlus(model=str(tiny_dir), adapter=str(out)).answer(_batch(2))["loglik"]
    assert not np.allclose(plain, tuned)


def test_resumed_run_ends_with_the_same_adapter(tiny_dir, export, tmp_path):
    from safetensors.torch import load_file

    from spbench.baselines.llava.finetune import finetune

    straight = finetune(_config(export, tiny_dir, tmp_path / "a"), progress=False)
    partial = finetune(_config(export, tiny_dir, tmp_path / "b", max_steps=1), progress=False)
    assert (partial / "checkpoint" / "trainer_state.pt").is_file()
    resumed = finetune(_config(export, tiny_dir, tmp_path / "b"), progress=False)
    a, b = load_file(str(straight / "adapter_model.safetensors")), load_file(str(resumed / "adapter_model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k].numpy(), b[k].numpy(), atol=1e-6, err_msg=k)
    log = (resumed / "train_log.csv").read_text().splitlines()
    assert log[0] == "step,loss,lr" and [r.split(",")[0] for r in log[1:]] == ["1", "2", "3"]
    assert not (resumed / "checkpoint").exists()
    finetune(_config(export, tiny_dir, tmp_path / "c", max_steps=1), progress=False)
    with pytest.raises(InvalidInputError, match="another run"):
        finetune(_config(export, tiny_dir, tmp_path / "c", seed=5), progress=False)


def test_trainable_parameter_count_matches_peft_and_the_7b_config(tiny_dir, export, tmp_path):
    from transformers import LlavaForConditionalGeneration

    from spbench.baselines.llava.finetune import add_lora, trainable_parameters

    net = LlavaForConditionalGeneration.from_pretrained(tiny_dir, local_files_only=True)
    net.requires_grad_(False)
    peft_model = add_lora(net, _config(export, tiny_dir, tmp_path / "x"))
    counted = sum(p.numel() for p in peft_model.parameters() if p.requires_grad)
    config = json.loads((tiny_dir / "config.json").read_text())
    assert trainable_parameters(config, r=4)["total"] == counted
    # llava-1.5-7b (Vicuna-7B: 4096 hidden, 11008 MLP, 32 layers; CLIP ViT-L/14: 1024) at r = 128, by hand:
    # 32 x 128 x (4 x 8192 + 3 x 15104) LoRA + (1024 x 4096 + 4096 + 4096 x 4096 + 4096) projector
    big = {
        "text_config": {
            "hidden_size": 4096,
            "intermediate_size": 11008,
            "num_hidden_layers": 32,
            "num_attention_heads": 32,
        },
        "vision_config": {"hidden_size": 1024},
    }
    assert trainable_parameters(big) == {"lora": 319_815_680, "projector": 20_979_712, "total": 340_795_392}
