"""grasp-llava and grasp-llava-plus: the paper's cloud model (§4, Fig. 8) through transformers' LLaVA.

The plugin loads ``LlavaForConditionalGeneration`` and ``AutoProcessor`` from a
local model directory (``-o model=DIR``, e.g. a copy of
``llava-hf/llava-1.5-7b-hf``; ``local_files_only=True``: nothing is fetched),
optionally a LoRA adapter written by :mod:`spbench.baselines.llava.finetune`
(``-o adapter=DIR``), and for each image

1. asks the paper's inference question (``In one word, tell me the suitable
   grasp type to grasp the object of interest``) in LLaVA-1.5's chat format
   and generates a short greedy answer, which :func:`spbench.baselines.llava.answers.parse_answer`
   maps onto the run's vocabulary (flag ``unparsed`` where it names no class);
2. scores every grasp name as the answer: the log-likelihood of the name's
   tokens after the prompt, softmaxed over the K classes, is the probability
   vector (so the cloud model has a confidence too).  The probabilities come
   from step 2 for every sample, parsed or not; flag ``answer_differs`` marks
   samples whose parsed answer is not the most likely name.

``grasp-llava-plus`` draws the paper's green focus star at the gaze first
(§6.2; ``spbench.data.focus.draw_focus``); ``grasp-llava`` sees the plain
image.  Images are padded to a square with the processor's mean colour (LLaVA-1.5's
``expand2square``) so that the processor's centre crop never cuts the star off.

Without ``model`` it stops with a one-line error: a randomly initialised LLaVA
cannot answer.  ``model=tiny`` is the one exception, for tests: a tiny random
LLaVA built offline into the cache (:mod:`spbench.baselines.llava.tiny`).
"""

from __future__ import annotations

import inspect
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from spbench.baselines.common import as_image_list, notice, to_float32_probs
from spbench.baselines.llava.answers import class_probs, parse_answer
from spbench.data.prompts import INFERENCE_QUESTION
from spbench.errors import PluginError
from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import load_vocabulary

if TYPE_CHECKING:  # torch is imported when the model loads (the models extra)
    import torch

#: Parameters of llava-hf/llava-1.5-7b-hf as its model card gives them (7.06 B, rounded): the
#: default configuration's metadata; an instance counts the model it loaded.
LLAVA_1_5_7B_PARAMETERS = 7_060_000_000
DTYPES = ("auto", "float32", "bfloat16", "float16")
HUB_HINT = (
    "download a LLaVA checkpoint on a machine with network, e.g. `hf download llava-hf/llava-1.5-7b-hf "
    "--local-dir DIR` (about 14 GB; a GPU with 24 GB or more), then pass -o model=DIR"
)


def _require_transformers() -> tuple[ModuleType, ModuleType]:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # belt and braces: every load is local_files_only already
    try:
        import torch
        import transformers
    except ImportError as exc:
        raise PluginError(
            f"grasp-llava needs torch and transformers ({exc}); install them with "
            "`pip install torch transformers` (and peft for adapters)"
        ) from None
    return torch, transformers


def expand_to_square(image: np.ndarray, fill: Sequence[int]) -> np.ndarray:
    """``image`` (H, W, 3) uint8 centred on a square canvas of side max(H, W) filled with ``fill`` (RGB 0..255)."""
    h, w = image.shape[:2]
    if h == w:
        return image
    side = max(h, w)
    out = np.empty((side, side, 3), dtype=np.uint8)
    out[:] = np.asarray(fill, dtype=np.uint8)
    top, left = (side - h) // 2, (side - w) // 2
    out[top : top + h, left : left + w] = image
    return out


def resolve_model_dir(model: str | None) -> Path:
    """The local model directory named by ``model`` (``tiny``: the cached tiny test model), checked."""
    if model is None or str(model).strip() == "":
        raise PluginError(
            "grasp-llava needs a local LLaVA model directory (-o model=DIR); a randomly initialised "
            f"LLaVA cannot answer, so there is no random fallback: {HUB_HINT} "
            "(model=tiny builds a tiny random one for tests only)"
        )
    if str(model) == "tiny":
        from spbench.baselines.llava.tiny import tiny_model_dir

        notice("grasp-llava: model=tiny is a tiny randomly initialised LLaVA for tests; its answers are noise")
        return tiny_model_dir()
    path = Path(str(model)).expanduser()
    if not path.is_dir():
        raise PluginError(
            f"grasp-llava: model {str(model)!r} is not a local directory and nothing is fetched at run time; {HUB_HINT}"
        )
    if not (path / "config.json").is_file():
        raise PluginError(
            f"grasp-llava: {path} has no config.json; expected a transformers model directory "
            "(save_pretrained layout, e.g. a local copy of llava-hf/llava-1.5-7b-hf)"
        )
    return path


def _count(n: int) -> str:
    return f"{n / 1e9:.2f} B" if n >= 1e9 else f"{n / 1e6:.2f} M"


def _cache_keyword(forward: Callable[..., Any]) -> str:
    """The name under which this transformers version's forward takes the KV cache."""
    return "cache" if "cache" in inspect.signature(forward).parameters else "past_key_values"


def _output_cache(output: Any) -> Any:  # a transformers model output and its KV cache
    cache = getattr(output, "cache", None)
    return cache if cache is not None else output.past_key_values


class GraspLLaVA(GraspModel):
    """LLaVA asked the paper's inference question; probabilities from the grasp names' likelihoods.

    Options: ``model`` (local model directory, required; ``tiny`` for tests),
    ``adapter`` (a LoRA adapter directory from ``python -m spbench.baselines.llava.finetune``),
    ``vocabulary`` (the run's, default v1), ``question``, ``max_new_tokens``
    (length of the generated answer, default 8), ``dtype`` (auto: bfloat16 on a GPU
    that has it, else float16; float32 on the CPU), ``device`` (the runner passes
    the resolved one), ``batch_size``, ``pad_square``, ``features`` (the last
    hidden state at the answer position, for density-aware calibration),
    ``threads`` (CPU threads).
    """

    NAME = "grasp-llava"
    FOCUS = False
    #: what each option means (``spbench models list --details``)
    OPTIONS = {
        "model": "local LLaVA model directory (required; 'tiny' for tests)",
        "adapter": "a LoRA adapter directory from python -m spbench.baselines.llava.finetune",
        "vocabulary": "the run's grasp vocabulary (a name or file)",
        "question": "the inference question asked for each image (default: the paper's)",
        "max_new_tokens": "length of the generated answer in tokens",
        "dtype": "auto: bfloat16 on a GPU that has it, else float16; float32 on the CPU",
        "device": "where the model runs (the runner passes the resolved one)",
        "batch_size": "images per generate() call",
        "pad_square": "pad each image to a square before the processor",
        "features": "return the last hidden state at the answer position (for density-aware calibration)",
        "threads": "CPU threads (torch.set_num_threads)",
    }
    metadata = ModelMetadata(
        name=NAME,
        version="1.0.0",
        parameters=LLAVA_1_5_7B_PARAMETERS,
        roles=("cloud",),
        input_resolution=None,
        uses_focus_point=False,
        latency_source="measured",
        vocabulary="v1",
        device="auto",
        description="LLaVA (transformers; a local checkpoint, e.g. llava-1.5-7b, plus an optional LoRA adapter) "
        "asked the paper's inference question; probabilities from the grasp names' log-likelihoods",
    )

    def __init__(
        self,
        model: str | None = None,
        adapter: str | None = None,
        vocabulary: str | None = None,
        question: str = INFERENCE_QUESTION,
        max_new_tokens: int = 8,
        dtype: str = "auto",
        device: str = "cpu",
        batch_size: int = 2,
        pad_square: bool = True,
        features: bool = True,
        threads: int | None = None,
    ):
        if dtype not in DTYPES:
            raise PluginError(f"{self.NAME}: dtype {dtype!r}; expected one of {', '.join(DTYPES)}")
        if int(max_new_tokens) < 1 or int(batch_size) < 1:
            raise PluginError(f"{self.NAME}: max_new_tokens and batch_size must be at least 1")
        model_dir = resolve_model_dir(model)
        torch, transformers = _require_transformers()
        self.torch = torch
        if threads:
            torch.set_num_threads(int(threads))
        self.device = torch.device(str(device))
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise PluginError(f"{self.NAME}: device {device!r} but torch sees no CUDA device; use device=cpu")
        self.dtype = self._dtype(dtype)
        self.vocab = load_vocabulary(vocabulary or "v1")
        self.question, self.max_new_tokens = str(question), int(max_new_tokens)
        self.batch_size, self.pad_square, self.want_features = int(batch_size), bool(pad_square), bool(features)
        self.model_dir = model_dir
        try:
            self.processor = transformers.AutoProcessor.from_pretrained(model_dir, local_files_only=True)
            net = transformers.LlavaForConditionalGeneration.from_pretrained(  # straight onto the GPU there
                model_dir,
                local_files_only=True,
                dtype=self.dtype,
                device_map=str(self.device) if self.device.type == "cuda" else None,
            )
        except (OSError, ValueError, KeyError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise PluginError(
                f"{self.NAME}: cannot load a LLaVA model and processor from {model_dir} ({first}); "
                "expected a llava-hf style directory (config, weights, tokenizer, processor)"
            ) from None
        self.adapter = None if adapter in (None, "") else str(adapter)
        if self.adapter is not None:  # merged: plain LLaVA modules again, LoRA costs nothing at inference
            net = self._load_adapter(net, self.adapter).merge_and_unload()
        self.net = net.to(self.device).eval()
        self.tokenizer = self.processor.tokenizer
        self.prompt = self._prompt()
        self.name_tokens = self._name_tokens()
        mean = getattr(self.processor.image_processor, "image_mean", None) or (0.5, 0.5, 0.5)
        self.fill = tuple(int(round(255 * m)) for m in mean)
        n_params = int(sum(p.numel() for p in self.net.parameters()))
        name = self.NAME
        self.metadata = ModelMetadata(
            name=name,
            version="1.0.0",
            parameters=n_params,
            roles=("cloud",),
            input_resolution=None,
            uses_focus_point=self.FOCUS,
            latency_source="measured",
            vocabulary=vocabulary or "v1",
            device="auto",
            description=f"LLaVA from {model_dir.name}"
            + (f" + LoRA adapter {Path(adapter).name}" if adapter else "")
            + f" ({_count(n_params)} parameters), asked the paper's inference question"
            + (" with the green focus star drawn" if self.FOCUS else "")
            + "; probabilities from the grasp names' log-likelihoods",
        )

    # ------------------------------------------------------------------ loading

    def _dtype(self, dtype: str) -> torch.dtype:
        th = self.torch  # the module, imported when the model loads
        if dtype == "auto":
            dtype = (
                "float32" if self.device.type != "cuda" else ("bfloat16" if th.cuda.is_bf16_supported() else "float16")
            )
        if self.device.type == "cpu" and dtype == "float16":
            raise PluginError(f"{self.NAME}: dtype float16 on the CPU is not supported; use float32 or bfloat16")
        chosen: torch.dtype = getattr(th, dtype)
        return chosen

    def _load_adapter(self, net: Any, adapter: str) -> Any:  # peft models are untyped
        path = Path(str(adapter)).expanduser()
        if not (path / "adapter_config.json").is_file():
            raise PluginError(
                f"{self.NAME}: adapter {str(adapter)!r} is not a LoRA adapter directory (no "
                "adapter_config.json); write one with `python -m spbench.baselines.llava.finetune`"
            )
        try:
            from peft import PeftModel  # optional extra: only for adapters
        except ImportError:
            raise PluginError(f"{self.NAME}: adapter={path} needs peft (`pip install peft`)") from None
        record = path / "spbench_finetune.json"
        if record.is_file():
            focus = json.loads(record.read_text()).get("focus")
            if focus is not None and bool(focus) != self.FOCUS:
                notice(
                    f"{self.NAME}: adapter {path.name} was trained on images "
                    f"{'with' if focus else 'without'} the focus star, but this variant draws "
                    f"{'it' if self.FOCUS else 'none'}; use {'grasp-llava-plus' if focus else 'grasp-llava'}"
                )
        return PeftModel.from_pretrained(net, str(path), local_files_only=True)

    def _prompt(self) -> str:
        conversation = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": self.question}]}]
        if getattr(self.processor, "chat_template", None):
            return str(self.processor.apply_chat_template(conversation, add_generation_prompt=True))
        return f"USER: <image>\n{self.question} ASSISTANT:"  # LLaVA-1.5's format

    def _name_tokens(self) -> list[list[int]]:
        """Token ids of each class's display name as the continuation of the prompt (a leading space)."""
        prompt_ids = self.tokenizer(self.prompt).input_ids
        out = []
        for g in self.vocab.grasp_types:
            full = self.tokenizer(f"{self.prompt} {g.display_name}").input_ids
            if full[: len(prompt_ids)] == prompt_ids and len(full) > len(prompt_ids):
                out.append(list(full[len(prompt_ids) :]))
            else:  # the tokenizer merged across the boundary: tokenise the name alone
                out.append(list(self.tokenizer(f" {g.display_name}", add_special_tokens=False).input_ids))
        return out

    # ------------------------------------------------------------------ inference

    def images(self, batch: Batch) -> list[np.ndarray]:
        """The images the model sees: the star drawn at the gaze (plus variant), padded to a square."""
        images = as_image_list(batch.images)
        if self.FOCUS:
            from spbench.data.focus import draw_focus

            images = [
                draw_focus(np.ascontiguousarray(img, dtype=np.uint8), tuple(f))
                for img, f in zip(images, np.asarray(batch.focus, dtype=np.float64))
            ]
        if self.pad_square:
            images = [expand_to_square(np.asarray(img, dtype=np.uint8), self.fill) for img in images]
        return images

    def _inputs(self, images: list[np.ndarray]) -> dict[str, torch.Tensor]:
        from PIL import Image

        inputs = self.processor(
            images=[Image.fromarray(np.asarray(i, dtype=np.uint8)) for i in images],
            text=[self.prompt] * len(images),
            return_tensors="pt",
            padding=True,
        )
        inputs = {k: v.to(self.device) for k, v in inputs.items()}
        inputs["pixel_values"] = inputs["pixel_values"].to(self.dtype)
        return inputs

    def _positions(self, mask: torch.Tensor) -> torch.Tensor:
        return (mask.long().cumsum(-1) - 1).clamp(min=0)

    def score(self, inputs: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray]:
        """(B, K) log-likelihoods of the grasp names after the prompt and (B, D) features."""
        torch = self.torch
        names = self.name_tokens
        key = _cache_keyword(self.net.model.forward)
        mask = inputs["attention_mask"]
        out = self.net.model(**inputs, position_ids=self._positions(mask), use_cache=True)
        last = out.last_hidden_state[:, -1]
        first = torch.log_softmax(self.net.lm_head(last).float(), dim=-1)  # (B, V)
        loglik = first[:, [t[0] for t in names]]
        longest = max(len(t) for t in names)
        if longest > 1:
            b, k = first.shape[0], len(names)
            pad = self.tokenizer.pad_token_id if self.tokenizer.pad_token_id is not None else 0
            feed = torch.full((k, longest - 1), pad, dtype=torch.long)
            target = torch.full((k, longest - 1), pad, dtype=torch.long)
            keep = torch.zeros((k, longest - 1), dtype=torch.bool)
            for j, t in enumerate(names):
                n = len(t) - 1
                feed[j, :n], target[j, :n], keep[j, :n] = torch.tensor(t[:-1]), torch.tensor(t[1:]), True
            cache = _output_cache(out)
            cache.batch_repeat_interleave(k)  # row i*k + j: sample i continued by name j
            feed, target, keep = (x.to(self.device).repeat(b, 1) for x in (feed, target, keep))
            full_mask = torch.cat([mask.repeat_interleave(k, dim=0), torch.ones_like(feed)], dim=1)
            start = mask.long().sum(-1).repeat_interleave(k)[:, None]
            positions = start + torch.arange(longest - 1, device=self.device)[None]
            cont = self.net.model(
                input_ids=feed, attention_mask=full_mask, position_ids=positions, use_cache=True, **{key: cache}
            )
            logp = torch.log_softmax(self.net.lm_head(cont.last_hidden_state).float(), dim=-1)
            picked = logp.gather(-1, target[..., None])[..., 0] * keep
            loglik = loglik + picked.sum(-1).view(b, k)
        return loglik.double().cpu().numpy(), last.float().cpu().numpy()

    def generate(self, inputs: dict[str, torch.Tensor]) -> list[str]:
        """The greedy answers (at most ``max_new_tokens`` tokens), decoded without special tokens."""
        pad = self.tokenizer.pad_token_id
        ids = self.net.generate(
            **inputs,
            max_new_tokens=self.max_new_tokens,
            do_sample=False,
            pad_token_id=pad if pad is not None else self.tokenizer.eos_token_id,
        )
        return list(self.tokenizer.batch_decode(ids[:, inputs["input_ids"].shape[1] :], skip_special_tokens=True))

    def answer(self, batch: Batch) -> dict[str, Any]:
        """Everything the model says about ``batch``: answers, parsed classes, log-likelihoods, probs, features."""
        answers, loglik, feats = [], [], []
        images = self.images(batch)
        with self.torch.inference_mode():
            for start in range(0, len(images), self.batch_size):
                inputs = self._inputs(images[start : start + self.batch_size])
                answers += self.generate(inputs)
                ll, f = self.score(inputs)
                loglik.append(ll)
                feats.append(f)
        scores = np.concatenate(loglik) if loglik else np.zeros((0, self.vocab.n_classes))
        parsed = [parse_answer(a, self.vocab) for a in answers]
        probs = class_probs(scores) if len(scores) else scores
        index = np.array([p.index if p.parsed else -1 for p in parsed], dtype=np.int64)
        return {
            "answers": answers,
            "parsed": parsed,
            "index": index,
            "loglik": scores,
            "probs": probs,
            "features": np.concatenate(feats) if feats else None,
            "flags": {
                "unparsed": index < 0,
                "answer_differs": (index >= 0) & (index != (probs.argmax(axis=1) if len(probs) else index)),
            },
        }

    def predict(self, batch: Batch) -> ModelOutput:
        said = self.answer(batch)
        return ModelOutput(
            probs=to_float32_probs(said["probs"]),
            features=said["features"] if self.want_features else None,
            flags=said["flags"],
        )


class GraspLLaVAPlus(GraspLLaVA):
    """grasp-llava with the paper's green focus star drawn at the gaze (§6.2)."""

    NAME = "grasp-llava-plus"
    FOCUS = True
    metadata = GraspLLaVA.metadata.model_copy(
        update={
            "name": NAME,
            "uses_focus_point": True,
            "description": GraspLLaVA.metadata.description + "; the green focus star drawn at the gaze",
        }
    )
