"""The paper's training recipe (§6.1), shared by the Grasp-ViT, Grasp-CLIP and Grasp-EffNet baselines.

Augmentation: a random crop (a square window of ``crop_min``..1 of the side,
at a random position, resized back), a horizontal flip (a mirrored object
keeps its grasp type) and a hue rotation of up to ``hue`` turns; structural
regularisation: dropout in the head and label smoothing; optimiser: Adam with
cosine annealing of the learning rate over all steps.  The epoch with the
best validation accuracy is kept (the earliest on ties; the last epoch when
there is no validation data).

Determinism: every random draw (shuffle, crops, flips, hues) comes from one
``torch.Generator`` seeded with ``seed``, dropout from torch's global
generator seeded with it too; on one machine and thread count two runs give
the same weights.  After each epoch the whole state (weights, optimiser,
scheduler, both generators, history, best weights) is written atomically to
``state.pt`` in the run folder, so a killed training resumes where it stopped
and ends with the weights an uninterrupted run would have.  The validation
curve is written as ``curve.csv`` and ``curve.png`` beside it.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from spbench.baselines.common import quiet
from spbench.io import write_bytes_atomic, write_text_atomic

STATE_FILE = "state.pt"
CURVE_CSV = "curve.csv"
CURVE_PNG = "curve.png"


@dataclass(frozen=True)
class Recipe:
    """Hyper-parameters of one training run (§6.1: the paper trains 400 epochs at batch 64)."""

    epochs: int = 3
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    label_smoothing: float = 0.1
    crop_min: float = 0.8
    flip: bool = True
    hue: float = 0.05

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"epochs {self.epochs} and batch_size {self.batch_size} must be >= 1")
        if not 0.1 <= self.crop_min <= 1.0:
            raise ValueError(f"crop_min {self.crop_min}; expected 0.1..1 (1 = no crop)")
        if not 0.0 <= self.hue <= 0.5:
            raise ValueError(f"hue {self.hue}; expected 0..0.5 turns")
        if not 0.0 <= self.label_smoothing < 1.0:
            raise ValueError(f"label_smoothing {self.label_smoothing}; expected 0 <= value < 1")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------- augmentation


def hue_matrices(angles: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) matrices rotating RGB colours by ``angles`` (radians) about the grey axis.

    Grey (r = g = b) is unchanged; a rotation by 2π/3 maps red to green.
    """
    cos, sin = torch.cos(angles), torch.sin(angles)
    third, root = 1.0 / 3.0, math.sqrt(1.0 / 3.0)
    a = cos + (1.0 - cos) * third
    b = third * (1.0 - cos) - root * sin
    c = third * (1.0 - cos) + root * sin
    rows = [torch.stack([a, b, c], -1), torch.stack([c, a, b], -1), torch.stack([b, c, a], -1)]
    return torch.stack(rows, -2)


def augment(x: torch.Tensor, recipe: Recipe, gen: torch.Generator) -> torch.Tensor:
    """Random crop + flip + hue of a (B, 3, S, S) float batch in [0, 1] (same shape back).

    Crops and flips are one affine resampling per image (bilinear); the draws come from ``gen``
    only (on the CPU), so they do not depend on the device.
    """
    n = x.shape[0]
    scale = recipe.crop_min + (1.0 - recipe.crop_min) * torch.rand(n, generator=gen)
    shift = (1.0 - scale)[:, None] * (2.0 * torch.rand(n, 2, generator=gen) - 1.0)  # window stays inside the image
    flip = (torch.rand(n, generator=gen) < 0.5) if recipe.flip else torch.zeros(n, dtype=torch.bool)
    hue = (2.0 * torch.rand(n, generator=gen) - 1.0) * recipe.hue * 2.0 * math.pi
    sign = torch.where(flip, -1.0, 1.0)
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = scale * sign
    theta[:, 1, 1] = scale
    theta[:, :, 2] = shift
    theta, hue = theta.to(x.device), hue.to(x.device)
    if recipe.crop_min < 1.0 or recipe.flip:
        grid = F.affine_grid(theta, list(x.shape), align_corners=False)
        x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    if recipe.hue > 0:
        x = torch.einsum("bij,bjhw->bihw", hue_matrices(hue), x).clamp_(0.0, 1.0)
    return x


# --------------------------------------------------------------------------- the loop


@dataclass
class TrainResult:
    """What :func:`train_classifier` returns: the kept weights and the per-epoch curve."""

    state_dict: dict[str, Any]
    history: list[dict[str, Any]]
    best_epoch: int
    resumed_from: int  # epochs found finished in state.pt (0: a fresh start)


def _to_cpu(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in state.items()}


def _accuracy(
    model: torch.nn.Module,
    x_val: torch.Tensor,
    y_val: torch.Tensor,
    prepare: Callable[[torch.Tensor], torch.Tensor],
    batch_size: int,
    device: str,
    amp: bool,
) -> float:
    model.eval()
    correct = 0
    with torch.inference_mode():
        for s in range(0, len(x_val), batch_size):
            xb = prepare(x_val[s : s + batch_size].to(device).float().div_(255.0))
            with autocast(device, amp):
                pred = model(xb).argmax(1)
            correct += int((pred.cpu() == y_val[s : s + batch_size]).sum())
    return correct / max(1, len(x_val))


def autocast(device: str, amp: bool) -> torch.autocast:
    """``torch.autocast`` in bfloat16 (float16 where bf16 is unsupported) on CUDA when ``amp``; else a no-op."""
    if amp and str(device).startswith("cuda"):
        dtype = torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
        return torch.autocast(device_type="cuda", dtype=dtype)
    return torch.autocast(device_type="cpu", enabled=False)


def train_classifier(
    model: torch.nn.Module,
    x_train: torch.Tensor,
    y_train: torch.Tensor,
    x_val: torch.Tensor | None,
    y_val: torch.Tensor | None,
    *,
    recipe: Recipe,
    seed: int,
    prepare: Callable[[torch.Tensor], torch.Tensor],
    folder: Path,
    device: str = "cpu",
    amp: bool = True,
    desc: str = "training",
    after_epoch: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train ``model`` (logits out) on uint8 (N, 3, S, S) images with the recipe; resumable in ``folder``.

    ``prepare`` maps an augmented [0, 1] batch to the network's input (normalisation).
    ``after_epoch(epoch)`` is called after each epoch's state is saved (tests use it to
    interrupt a run).  On return, ``model`` holds the kept (best-val) weights.
    """
    from tqdm import tqdm

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model.to(device)
    steps_per_epoch = max(1, -(-len(x_train) // recipe.batch_size))
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=recipe.lr, weight_decay=recipe.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=recipe.epochs * steps_per_epoch)
    scaler = torch.amp.GradScaler(
        "cuda", enabled=amp and str(device).startswith("cuda") and not torch.cuda.is_bf16_supported()
    )
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    history: list[dict[str, Any]] = []
    best_acc, best_epoch, best_state = -1.0, -1, None
    start_epoch = 0
    state_path = folder / STATE_FILE
    if state_path.is_file():
        state = torch.load(state_path, map_location="cpu", weights_only=True)
        if state.get("recipe") == recipe.to_dict() and state.get("seed") == seed:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            sched.load_state_dict(state["scheduler"])
            gen.set_state(state["generator"])
            torch.set_rng_state(state["torch_rng"])
            if state.get("cuda_rng") is not None and torch.cuda.is_available():
                torch.cuda.set_rng_state_all(state["cuda_rng"])
            history, best_acc, best_epoch = state["history"], state["best_acc"], state["best_epoch"]
            best_state, start_epoch = state["best_state"], int(state["epoch"])
    bar = tqdm(total=recipe.epochs, initial=start_epoch, desc=desc, unit="epoch", leave=False, disable=quiet())
    for epoch in range(start_epoch, recipe.epochs):
        model.train()
        t0, c0 = time.perf_counter(), time.process_time()
        order = torch.randperm(len(x_train), generator=gen)
        total, seen = 0.0, 0
        for s in range(0, len(x_train), recipe.batch_size):
            idx = order[s : s + recipe.batch_size]
            xb = augment(x_train[idx].to(device).float().div_(255.0), recipe, gen)
            yb = y_train[idx].to(device)
            with autocast(device, amp):
                loss = F.cross_entropy(model(prepare(xb)).float(), yb, label_smoothing=recipe.label_smoothing)
            opt.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()  # type: ignore[no-untyped-call]  # torch leaves backward unannotated
            scaler.step(opt)
            scaler.update()
            sched.step()
            total += float(loss.detach()) * len(idx)
            seen += len(idx)
        has_val = x_val is not None and len(x_val) > 0
        acc = (
            _accuracy(model, x_val, y_val, prepare, recipe.batch_size, device, amp)
            if has_val and x_val is not None and y_val is not None
            else float("nan")
        )
        row = {
            "epoch": epoch + 1,
            "train_loss": total / max(1, seen),
            "val_accuracy": acc,
            "lr": float(opt.param_groups[0]["lr"]),
            "seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0,
        }
        history.append(row)
        score = acc if has_val else float(epoch)
        if score > best_acc:  # strict: the earliest best epoch wins ties
            best_acc, best_epoch, best_state = score, epoch + 1, _to_cpu(model.state_dict())
        _save_state(
            state_path,
            {
                "recipe": recipe.to_dict(),
                "seed": seed,
                "epoch": epoch + 1,
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "generator": gen.get_state(),
                "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
                "history": history,
                "best_acc": best_acc,
                "best_epoch": best_epoch,
                "best_state": best_state,
            },
        )
        write_curve(folder, history)
        bar.set_postfix(loss=f"{row['train_loss']:.3f}", val_acc=f"{acc:.3f}")
        bar.update(1)
        if after_epoch is not None:
            after_epoch(epoch + 1)
    bar.close()
    assert best_state is not None, "no epoch ran and no checkpoint held a best state"  # epochs >= 1
    model.load_state_dict(best_state)
    model.eval()
    return TrainResult(state_dict=best_state, history=history, best_epoch=best_epoch, resumed_from=start_epoch)


def _save_state(path: Path, state: dict[str, Any]) -> None:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    write_bytes_atomic(path, buffer.getvalue())


# --------------------------------------------------------------------------- curve


def write_curve(folder: Path, history: list[dict[str, Any]]) -> None:
    """``curve.csv`` (one row per epoch) and ``curve.png`` (train loss and validation accuracy)."""
    fields = ["epoch", "train_loss", "val_accuracy", "lr", "seconds", "cpu_seconds"]
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in history:
        writer.writerow({k: row[k] for k in fields})
    write_text_atomic(Path(folder) / CURVE_CSV, text.getvalue())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(epochs, [r["train_loss"] for r in history], "o-", color="tab:blue", label="train loss")
    ax.set_xlabel("epoch")
    ax.set_ylabel("train loss")
    ax2 = ax.twinx()
    ax2.plot(epochs, [r["val_accuracy"] for r in history], "s-", color="tab:orange", label="val accuracy")
    ax2.set_ylabel("validation accuracy")
    ax2.set_ylim(0, 1)
    fig.legend(loc="upper center", ncol=2, fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    write_bytes_atomic(Path(folder) / CURVE_PNG, buffer.getvalue())


def stack_uint8(arrays: list[np.ndarray], size: int) -> torch.Tensor:
    """(N, 3, size, size) uint8 tensor of (h, w, 3) uint8 arrays, each resized (bilinear, antialiased)."""
    out = torch.empty((len(arrays), 3, size, size), dtype=torch.uint8)
    for i, a in enumerate(arrays):
        t = torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)[None].float()
        if t.shape[-2:] != (size, size):
            t = F.interpolate(t, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        out[i] = t[0].round().clamp_(0, 255).to(torch.uint8)
    return out
