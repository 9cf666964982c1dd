"""A tiny, randomly initialised LLaVA saved like a real checkpoint (tests and docs only).

:func:`build_tiny_llava` writes a model directory that loads through exactly the
path a real one (e.g. a local copy of ``llava-hf/llava-1.5-7b-hf``) takes:
``LlavaForConditionalGeneration.from_pretrained`` and
``AutoProcessor.from_pretrained`` with ``local_files_only=True``.  Everything is
built offline: a tiny CLIP vision tower and a tiny Llama (random weights,
seeded), a byte-level BPE tokenizer trained with the ``tokenizers`` library on
the prompts and the grasp names, a CLIP image processor constructed from
parameters and LLaVA-1.5's chat template.  Its answers are noise: it exists to
test the plugin and the LoRA recipe, never to be scored.

``python -m spbench.baselines.llava.tiny DIR`` writes one.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from transformers import PreTrainedTokenizerFast

#: Version of the tiny layout: the cache folder of ``model=tiny`` carries it.
TINY_VERSION = "1"

#: LLaVA-1.5's conversation format (``USER: <image>\n<question> ASSISTANT:``), as in llava-hf's processors.
CHAT_TEMPLATE = (
    "{% for message in messages %}"
    "{% if message['role'] != 'system' %}{{ message['role'].upper() + ': ' }}{% endif %}"
    "{% for content in message['content'] | selectattr('type', 'equalto', 'image') %}{{ '<image>\n' }}{% endfor %}"
    "{% for content in message['content'] | selectattr('type', 'equalto', 'text') %}"
    "{{ content['text'] + ' ' }}{% endfor %}"
    "{% endfor %}"
    "{% if add_generation_prompt %}{{ 'ASSISTANT:' }}{% endif %}"
)

SPECIAL_TOKENS = ("<unk>", "<s>", "</s>", "<pad>", "<image>")
IMAGE_SIZE = 32
PATCH_SIZE = 8


def _corpus() -> list[str]:
    """Text the tokenizer is trained on: the questions, the chat roles, grasp names and digits."""
    from spbench.baselines.llava.answers import FEIX_NAMES
    from spbench.data.prompts import INFERENCE_QUESTION, TRAIN_QUESTION
    from spbench.vocabulary import default_vocabulary

    names = [g.display_name for g in default_vocabulary().grasp_types] + list(FEIX_NAMES.values())
    lines = [f"USER: <image>\n{TRAIN_QUESTION} ASSISTANT: The suitable grasp type is {n}." for n in names]
    lines += [f"USER: <image>\n{INFERENCE_QUESTION} ASSISTANT: {n}" for n in names]
    lines += [
        "The object of interest is a cylinder about 12.5 cm on its longest side and 3.0 cm on its shortest.",
        "0 1 2 3 4 5 6 7 8 9 Feix number",
    ]
    return lines


def build_tokenizer(vocab_size: int = 400) -> PreTrainedTokenizerFast:
    """A byte-level BPE ``PreTrainedTokenizerFast`` (any text encodes; no unknown bytes), trained offline."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=list(SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tok.train_from_iterator(_corpus(), trainer=trainer)
    return PreTrainedTokenizerFast(  # type: ignore[no-untyped-call]  # transformers leaves it unannotated
        tokenizer_object=tok,
        unk_token="<unk>",
        bos_token="<s>",
        eos_token="</s>",
        pad_token="<pad>",
        padding_side="left",
        extra_special_tokens={"image_token": "<image>"},
        model_max_length=1024,
    )


def build_tiny_llava(out: str | Path, *, seed: int = 0, hidden: int = 32, layers: int = 2) -> Path:
    """Write a tiny random LLaVA model directory (weights, config, tokenizer, processor) to ``out``."""
    import torch
    from transformers import (
        CLIPImageProcessor,
        CLIPVisionConfig,
        LlamaConfig,
        LlavaConfig,
        LlavaForConditionalGeneration,
        LlavaProcessor,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tokenizer = build_tokenizer()
    image_token_id = tokenizer.convert_tokens_to_ids("<image>")
    vision = CLIPVisionConfig(
        hidden_size=hidden,
        intermediate_size=2 * hidden,
        num_hidden_layers=layers,
        num_attention_heads=2,
        image_size=IMAGE_SIZE,
        patch_size=PATCH_SIZE,
        projection_dim=hidden,
    )
    text = LlamaConfig(
        vocab_size=len(tokenizer),
        hidden_size=hidden,
        intermediate_size=2 * hidden,
        num_hidden_layers=layers,
        num_attention_heads=2,
        num_key_value_heads=2,
        max_position_embeddings=256,
        bos_token_id=tokenizer.bos_token_id,
        eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id,
    )
    config = LlavaConfig(
        vision_config=vision,
        text_config=text,
        image_token_id=image_token_id,  # type: ignore[call-arg]  # accepted (the config sets image_token_index too)
        vision_feature_layer=-2,
        vision_feature_select_strategy="default",
    )
    torch.manual_seed(seed)
    model = LlavaForConditionalGeneration(config).eval()  # type: ignore[no-untyped-call]  # (as above)
    model.generation_config.pad_token_id = tokenizer.pad_token_id
    model.generation_config.eos_token_id = tokenizer.eos_token_id
    image_processor = CLIPImageProcessor(
        size={"shortest_edge": IMAGE_SIZE}, crop_size={"height": IMAGE_SIZE, "width": IMAGE_SIZE}
    )
    processor = LlavaProcessor(  # type: ignore[no-untyped-call]  # (as above)
        image_processor=image_processor,
        tokenizer=tokenizer,
        patch_size=PATCH_SIZE,
        vision_feature_select_strategy="default",
        num_additional_image_tokens=1,
        chat_template=CHAT_TEMPLATE,
    )
    model.save_pretrained(out)
    processor.save_pretrained(out)
    (out / "spbench_tiny.json").write_text(
        json.dumps({"tiny_version": TINY_VERSION, "seed": seed, "note": "random weights: for tests only"}) + "\n"
    )
    return out


def tiny_model_dir(seed: int = 0) -> Path:
    """The cached tiny model of ``model=tiny`` (``$SPBENCH_CACHE/llava/tiny-v<version>-s<seed>``), built once."""
    import os
    import shutil
    import tempfile

    from spbench.data.graspsynth import cache_root

    folder = cache_root() / "llava" / f"tiny-v{TINY_VERSION}-s{seed}"
    if (folder / "spbench_tiny.json").is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tiny-", dir=folder.parent))
    build_tiny_llava(tmp, seed=seed)
    try:
        os.replace(tmp, folder)  # atomic: a concurrent builder's folder wins, ours is dropped
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m spbench.baselines.llava.tiny OUT_DIR")
    print(build_tiny_llava(sys.argv[1]))
