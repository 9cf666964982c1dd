"""The LoRA recipe of Table 1 (peft) on the conversations ``spbench data export llava`` writes.

::

    spbench data export llava --out EXPORT            # train side of seed0, focus star drawn
    python -m spbench.baselines.llava.finetune --data EXPORT --model DIR --out ADAPTER
    spbench evaluate grasp-llava-plus -o model=DIR -o adapter=ADAPTER ...

Table 1: LoRA r = 128, alpha = 256 on every linear layer of the language model
(the vision tower stays frozen), the multimodal projector trained in full at
2e-5, LoRA at 2e-4, AdamW, 3 % linear warm-up then cosine decay, one epoch,
batch size 16 (micro-batches with gradient accumulation), model max length
1024.  The loss covers the answer tokens only (the prompt, the image tokens and
padding are masked), and the prompt is LLaVA-1.5's chat format around the
export's training question, exactly as the plugin builds its inference prompt.

On CUDA the base model is loaded in bfloat16 (float16 where bfloat16 is
missing, with a gradient scaler) under autocast; ``--gradient-checkpointing``
lowers activation memory.  Every ``--save-every`` optimizer steps the adapter,
optimizer, scheduler and step go to ``ADAPTER/checkpoint`` (swapped in
atomically); run the same command again after a kill and it resumes there.
The data order is a seeded permutation and the dropout seed is set per step,
so a resumed run ends with the same adapter as an uninterrupted one.  The
result is a peft adapter directory (``adapter_config.json``,
``adapter_model.safetensors``) plus ``spbench_finetune.json`` (the recipe, the
data and whether its images carry the focus star) and ``train_log.csv``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spbench.errors import InvalidInputError, PluginError, SpbenchError

if TYPE_CHECKING:
    import torch
    from peft import PeftMixedModel, PeftModel
    from torch import nn
    from torch.optim.lr_scheduler import LRScheduler

#: Linear layers of the language model (Llama/Mistral/Vicuna names), not those of the CLIP tower.
LANGUAGE_LINEAR = r".*language_model.*\.(q_proj|k_proj|v_proj|o_proj|gate_proj|up_proj|down_proj)"
PROJECTOR = "multi_modal_projector"
IGNORE = -100


@dataclass(frozen=True)
class FinetuneConfig:
    """One fine-tuning run; defaults are Table 1 of the paper."""

    data: str
    model: str
    out: str
    lora_r: int = 128
    lora_alpha: int = 256
    lora_dropout: float = 0.05
    learning_rate: float = 2e-4
    projector_learning_rate: float = 2e-5
    epochs: int = 1
    batch_size: int = 16
    micro_batch_size: int = 4
    warmup_ratio: float = 0.03
    max_length: int = 1024
    seed: int = 0
    save_every: int = 50
    max_steps: int | None = None  # stop after this many optimizer steps (a smoke test), None = all
    device: str = "auto"
    dtype: str = "auto"
    gradient_checkpointing: bool = False
    pad_square: bool = True

    def recipe(self) -> dict[str, object]:
        """What must match for a checkpoint to be resumed (everything but paths and the stop/save points)."""
        skip = {"data", "out", "save_every", "max_steps", "device"}  # the data enter by their hash
        return {k: v for k, v in asdict(self).items() if k not in skip}


def load_conversations(data: str | Path) -> tuple[Path, list[dict[str, Any]]]:
    """The export folder holding ``conversations.json`` (``data`` or its ``train/``) and its records."""
    root = Path(data).expanduser()
    if not (root / "conversations.json").is_file() and (root / "train" / "conversations.json").is_file():
        root = root / "train"
    path = root / "conversations.json"
    if not path.is_file():
        raise InvalidInputError(
            f"{path}: no conversations here; write them with `spbench data export llava --out {data}`"
        )
    records = json.loads(path.read_text())
    if not isinstance(records, list) or not records:
        raise InvalidInputError(f"{path}: expected a non-empty list of conversations")
    for n, r in enumerate(records):
        turns = r.get("conversations") if isinstance(r, dict) else None
        if not (
            isinstance(turns, list)
            and len(turns) == 2
            and "image" in r
            and [t.get("from") for t in turns] == ["human", "gpt"]
        ):
            raise InvalidInputError(f"{path}: record {n} is not {{'image', 'conversations': [human, gpt]}}")
        if not (root / r["image"]).is_file():
            raise InvalidInputError(f"{path}: record {n} names image {r['image']!r}, which is missing under {root}")
    return root, records


def split_question(human: str) -> str:
    """The question text of a human turn (``<image>\\n`` removed: the chat template places the image)."""
    return human.replace("<image>", "").strip()


class ConversationEncoder:
    """Turns one conversation into ``input_ids``, ``labels`` (answer tokens only) and ``pixel_values``."""

    # processor: a transformers processor (AutoProcessor picks its class at run time; untyped here)
    def __init__(self, processor: Any, *, max_length: int, pad_square: bool) -> None:
        from spbench.baselines.llava.model import expand_to_square

        self.processor, self.max_length, self.pad_square = processor, int(max_length), bool(pad_square)
        self.expand = expand_to_square
        mean = getattr(processor.image_processor, "image_mean", None) or (0.5, 0.5, 0.5)
        self.fill = tuple(int(round(255 * m)) for m in mean)

    def prompt(self, question: str) -> str:
        conversation = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": question}]}]
        if getattr(self.processor, "chat_template", None):
            text: str = self.processor.apply_chat_template(conversation, add_generation_prompt=True)
            return text
        return f"USER: <image>\n{question} ASSISTANT:"

    def __call__(self, record: dict[str, Any], root: Path) -> dict[str, torch.Tensor]:
        from PIL import Image

        image = np.asarray(Image.open(root / record["image"]).convert("RGB"))
        if self.pad_square:
            image = self.expand(image, self.fill)
        human, gpt = record["conversations"]
        prompt = self.prompt(split_question(human["value"]))
        eos = self.processor.tokenizer.eos_token or ""
        pil = Image.fromarray(image)
        prompt_ids = self.processor(images=[pil], text=[prompt], return_tensors="pt")["input_ids"][0]
        full = self.processor(images=[pil], text=[f"{prompt} {gpt['value']}{eos}"], return_tensors="pt")
        ids = full["input_ids"][0]
        n_prompt = len(prompt_ids)
        if n_prompt >= self.max_length:
            raise InvalidInputError(
                f"record {record.get('id')!r}: the prompt alone is {n_prompt} tokens, over max_length {self.max_length}"
            )
        ids = ids[: self.max_length]
        labels = ids.clone()
        labels[:n_prompt] = IGNORE
        return {"input_ids": ids, "labels": labels, "pixel_values": full["pixel_values"][0]}


def collate(examples: list[dict[str, torch.Tensor]], pad_id: int) -> dict[str, torch.Tensor]:
    """Right-padded batch: ``input_ids``, ``attention_mask``, ``labels`` (-100 on padding), ``pixel_values``."""
    import torch

    longest = max(len(e["input_ids"]) for e in examples)
    ids = torch.full((len(examples), longest), pad_id, dtype=torch.long)
    labels = torch.full((len(examples), longest), IGNORE, dtype=torch.long)
    mask = torch.zeros((len(examples), longest), dtype=torch.long)
    for i, e in enumerate(examples):
        n = len(e["input_ids"])
        ids[i, :n], labels[i, :n], mask[i, :n] = e["input_ids"], e["labels"], 1
    return {
        "input_ids": ids,
        "attention_mask": mask,
        "labels": labels,
        "pixel_values": torch.stack([e["pixel_values"] for e in examples]),
    }


def add_lora(net: nn.Module, config: FinetuneConfig) -> PeftModel | PeftMixedModel:
    """``net`` wrapped by peft: LoRA on the language model's linear layers, the projector trained in full."""
    from peft import LoraConfig, get_peft_model

    lora = LoraConfig(
        r=config.lora_r,
        lora_alpha=config.lora_alpha,
        lora_dropout=config.lora_dropout,
        target_modules=LANGUAGE_LINEAR,
        modules_to_save=[PROJECTOR],
        bias="none",
    )
    return get_peft_model(net, lora)


def trainable_parameters(model_config: Mapping[str, Any], r: int = 128) -> dict[str, int]:
    """Trainable parameters of the recipe from a LLaVA ``config.json`` dict (no weights needed).

    LoRA adds r x (in + out) per adapted linear layer: q, k, v, o, gate, up and down of every
    language-model layer (k and v project to the key/value heads); the projector (two linear
    layers with biases, vision hidden -> text hidden -> text hidden) is trained in full.
    """
    text, vision = model_config["text_config"], model_config["vision_config"]
    h, inter, layers = int(text["hidden_size"]), int(text["intermediate_size"]), int(text["num_hidden_layers"])
    heads = int(text["num_attention_heads"])
    head_dim = int(text.get("head_dim") or h // heads)
    kv = int(text.get("num_key_value_heads") or heads) * head_dim
    q_out = heads * head_dim
    shapes = [(h, q_out), (h, kv), (h, kv), (q_out, h), (h, inter), (h, inter), (inter, h)]
    lora = layers * sum(r * (a + b) for a, b in shapes)
    v = int(vision["hidden_size"])
    projector = v * h + h + h * h + h
    return {"lora": lora, "projector": projector, "total": lora + projector}


def parameter_groups(peft_model: nn.Module, config: FinetuneConfig) -> list[dict[str, Any]]:
    """LoRA matrices at ``learning_rate``, the projector's trainable copy at ``projector_learning_rate``."""
    lora: list[Any] = []  # torch parameters (peft's model is untyped)
    projector: list[Any] = []
    for name, p in peft_model.named_parameters():
        if p.requires_grad:
            (projector if PROJECTOR in name else lora).append(p)
    return [{"params": lora, "lr": config.learning_rate}, {"params": projector, "lr": config.projector_learning_rate}]


def _data_hash(records: list[dict[str, Any]]) -> str:
    return hashlib.sha256(json.dumps(records, sort_keys=True).encode()).hexdigest()[:16]


def _save_checkpoint(
    out: Path,
    peft_model: PeftModel | PeftMixedModel,
    optimizer: torch.optim.Optimizer,
    scheduler: LRScheduler,
    scaler: torch.amp.GradScaler | None,
    step: int,
    meta: Mapping[str, object],
) -> None:
    """Adapter + trainer state into ``out/checkpoint``, written beside it and swapped in."""
    import torch

    new, old, final = out / "checkpoint.new", out / "checkpoint.old", out / "checkpoint"
    shutil.rmtree(new, ignore_errors=True)
    peft_model.save_pretrained(str(new))
    torch.save(
        {
            "step": step,
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "scaler": None if scaler is None else scaler.state_dict(),
            "meta": meta,
        },
        new / "trainer_state.pt",
    )
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(new, final)
    shutil.rmtree(old, ignore_errors=True)


def _resume(
    out: Path,
    peft_model: PeftModel | PeftMixedModel,
    optimizer: torch.optim.Optimizer,
    scheduler: LRScheduler,
    scaler: torch.amp.GradScaler | None,
    meta: Mapping[str, object],
) -> int:
    """The step to continue from (0 without a checkpoint); refuses a checkpoint of another recipe."""
    import torch
    from peft import set_peft_model_state_dict
    from safetensors.torch import load_file

    folder = out / "checkpoint"
    if not (folder / "trainer_state.pt").is_file():
        return 0
    state = torch.load(folder / "trainer_state.pt", map_location="cpu", weights_only=False)
    if state["meta"] != meta:
        raise InvalidInputError(
            f"{folder}: a checkpoint of another run (recipe or data differ); use another "
            "--out, or delete that checkpoint to start over"
        )
    set_peft_model_state_dict(peft_model, load_file(str(folder / "adapter_model.safetensors")))
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    if scaler is not None and state["scaler"] is not None:
        scaler.load_state_dict(state["scaler"])
    return int(state["step"])


def finetune(config: FinetuneConfig, *, progress: bool = True) -> Path:
    """Run (or resume) the recipe; returns the adapter directory ``config.out``."""
    import torch
    from tqdm.auto import tqdm
    from transformers import AutoProcessor, LlavaForConditionalGeneration, get_cosine_schedule_with_warmup

    from spbench.baselines.llava.model import resolve_model_dir
    from spbench.io import write_json_atomic, write_text_atomic
    from spbench.system.devices import resolve_device

    if config.batch_size % config.micro_batch_size:
        raise InvalidInputError(
            f"--batch-size {config.batch_size} is not a multiple of --micro-batch-size {config.micro_batch_size}"
        )
    root, records = load_conversations(config.data)
    model_dir = resolve_model_dir(config.model)
    device = torch.device(
        resolve_device(config.device)["device"] if config.device in ("auto", "cuda") else config.device
    )
    if config.dtype == "auto":
        dtype = (
            (torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16)
            if device.type == "cuda"
            else torch.float32
        )
    else:
        dtype = getattr(torch, config.dtype)
    out = Path(config.out).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    # transformers' Auto* factories and these PreTrainedModel methods are unannotated
    processor = AutoProcessor.from_pretrained(model_dir, local_files_only=True)  # type: ignore[no-untyped-call]
    net = LlavaForConditionalGeneration.from_pretrained(model_dir, local_files_only=True, dtype=dtype)
    net.requires_grad_(False)
    if config.gradient_checkpointing:
        kwargs = {"use_reentrant": False}
        if hasattr(net, "activation_checkpointing_enable"):  # transformers >= 5.x's name
            net.activation_checkpointing_enable(activation_checkpointing_kwargs=kwargs)
        else:
            net.gradient_checkpointing_enable(gradient_checkpointing_kwargs=kwargs)  # type: ignore[no-untyped-call]
        net.enable_input_require_grads()  # type: ignore[no-untyped-call]
    torch.manual_seed(config.seed)  # LoRA A's random initialisation (a resume overwrites it with the checkpoint)
    peft_model = add_lora(net, config).to(device)
    peft_model.train()
    encoder = ConversationEncoder(processor, max_length=config.max_length, pad_square=config.pad_square)
    pad_id = processor.tokenizer.pad_token_id
    pad_id = pad_id if pad_id is not None else processor.tokenizer.eos_token_id

    steps_per_epoch = math.ceil(len(records) / config.batch_size)
    total = steps_per_epoch * config.epochs
    stop = total if config.max_steps is None else min(total, int(config.max_steps))
    optimizer = torch.optim.AdamW(parameter_groups(peft_model, config), weight_decay=0.0)
    scheduler = get_cosine_schedule_with_warmup(optimizer, math.ceil(config.warmup_ratio * total), total)
    scaler = torch.amp.GradScaler("cuda") if device.type == "cuda" and dtype == torch.float16 else None
    meta = {"recipe": config.recipe(), "data_hash": _data_hash(records), "model": str(model_dir)}
    record = out / "spbench_finetune.json"
    if record.is_file() and (out / "adapter_model.safetensors").is_file():
        done = json.loads(record.read_text())
        if {k: done.get(k) for k in meta} == meta and done.get("steps") == stop:
            return out  # this run is complete: the same command again is a no-op
    step = _resume(out, peft_model, optimizer, scheduler, scaler, meta)
    log = out / "train_log.csv"
    rows = log.read_text().splitlines()[1 : step + 1] if step and log.is_file() else []

    bar = tqdm(total=stop, initial=step, desc="grasp-llava LoRA", unit="step", disable=not progress)
    while step < stop:
        epoch, in_epoch = divmod(step, steps_per_epoch)
        order = np.random.default_rng(config.seed + epoch).permutation(len(records))
        chosen = order[in_epoch * config.batch_size : (in_epoch + 1) * config.batch_size]
        torch.manual_seed(config.seed * 1_000_003 + step)  # dropout of this step, the same after a resume
        optimizer.zero_grad(set_to_none=True)
        loss_sum = 0.0
        micro = [chosen[i : i + config.micro_batch_size] for i in range(0, len(chosen), config.micro_batch_size)]
        for part in micro:
            batch = collate([encoder(records[int(i)], root) for i in part], pad_id)
            batch = {k: v.to(device) for k, v in batch.items()}
            batch["pixel_values"] = batch["pixel_values"].to(dtype)
            with torch.autocast(device_type=device.type, dtype=dtype, enabled=device.type == "cuda"):
                loss = peft_model(**batch, use_cache=False).loss * (len(part) / len(chosen))
            (scaler.scale(loss) if scaler is not None else loss).backward()
            loss_sum += float(loss.detach())
        if scaler is not None:
            scaler.step(optimizer)
            scaler.update()
        else:
            optimizer.step()
        scheduler.step()
        step += 1
        rows.append(f"{step},{loss_sum:.6f},{scheduler.get_last_lr()[0]:.3e}")
        bar.update(1)
        bar.set_postfix(epoch=epoch, loss=f"{loss_sum:.4f}")
        if step % config.save_every == 0 or step == stop:
            write_text_atomic(log, "step,loss,lr\n" + "\n".join(rows) + "\n")
            _save_checkpoint(out, peft_model, optimizer, scheduler, scaler, step, meta)
    bar.close()
    peft_model.save_pretrained(str(out))
    write_json_atomic(
        record,
        {
            **meta,
            "steps": step,
            "total_steps": total,
            "n_conversations": len(records),
            "data": str(root),
            "focus": _focus_drawn(root),
            "device": str(device),
            "dtype": str(dtype).replace("torch.", ""),
        },
    )
    if step == total:  # finished: the adapter and its record replace the checkpoint (kept after --max-steps)
        shutil.rmtree(out / "checkpoint", ignore_errors=True)
    return out


def _focus_drawn(root: Path) -> bool | None:
    """Whether the export drew the focus star (its ``export.json`` says so), else None (unknown)."""
    for path in (root / "export.json", root.parent / "export.json"):
        if path.is_file():
            value = json.loads(path.read_text()).get("focus")
            return None if value is None else bool(value)
    return None


def main(argv: list[str] | None = None) -> int:
    import argparse

    defaults = FinetuneConfig(data="", model="", out="")
    parser = argparse.ArgumentParser(
        prog="python -m spbench.baselines.llava.finetune",
        description="LoRA fine-tuning of LLaVA on `spbench data export llava` "
        "conversations (the paper's Table 1 recipe); resumable.",
    )
    parser.add_argument("--data", required=True, help="an export folder holding conversations.json (or train/)")
    parser.add_argument("--model", required=True, help="a local LLaVA model directory (or 'tiny' for a test)")
    parser.add_argument("--out", required=True, help="the adapter directory to write (and resume in)")
    for field, kind in (
        ("lora_r", int),
        ("lora_alpha", int),
        ("lora_dropout", float),
        ("learning_rate", float),
        ("projector_learning_rate", float),
        ("epochs", int),
        ("batch_size", int),
        ("micro_batch_size", int),
        ("warmup_ratio", float),
        ("max_length", int),
        ("seed", int),
        ("save_every", int),
        ("max_steps", int),
        ("device", str),
        ("dtype", str),
    ):
        parser.add_argument(
            "--" + field.replace("_", "-"),
            type=kind,
            default=getattr(defaults, field),
            help=f"default: {getattr(defaults, field)}",
        )
    parser.add_argument("--gradient-checkpointing", action="store_true", help="trade compute for memory")
    parser.add_argument(
        "--no-pad-square",
        dest="pad_square",
        action="store_false",
        help="do not pad images to a square before the processor (the plugin pads by default)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = vars(parser.parse_args(argv))
    quiet = args.pop("quiet")
    try:
        out = finetune(FinetuneConfig(**args), progress=not quiet)
    except (SpbenchError, PluginError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
