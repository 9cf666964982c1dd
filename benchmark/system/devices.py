"""The device a model runs on: its declared preference (``ModelMetadata.device``) resolved here.

``cpu`` (the default) is never changed.  ``cuda`` and ``auto`` take the first
visible CUDA device when torch sees one (under Ray or SLURM that is the GPU the
scheduler assigned, through ``CUDA_VISIBLE_DEVICES``), else the CPU, and say so
in ``note``.  The runner passes the resolved device to a model whose
constructor takes a ``device`` argument (unless ``-o device=…`` was given) and,
on CUDA, times latency with the device synchronised before and after every
call, so that asynchronous kernel launches are not mistaken for finished work.
"""

from __future__ import annotations

import importlib
import inspect
import platform
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

PREFERENCES = ("cpu", "cuda", "auto")


def cpu_name() -> str:
    """The CPU model (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def _torch(torch_module: ModuleType | None = None) -> ModuleType | None:
    if torch_module is not None:
        return torch_module
    if "torch" in sys.modules:
        return sys.modules["torch"]
    try:
        return importlib.import_module("torch")  # only for a model that asked for cuda/auto
    except ImportError:
        return None


def resolve_device(preference: str = "cpu", *, torch_module: ModuleType | None = None) -> dict[str, str]:
    """``{"requested", "type" ("cpu"/"cuda"), "device" ("cpu"/"cuda:0"), "name"[, "note"]}``."""
    if preference not in PREFERENCES:
        raise ValueError(f"device preference {preference!r}: expected one of {', '.join(PREFERENCES)}")
    if preference == "cpu":
        return {"requested": "cpu", "type": "cpu", "device": "cpu", "name": cpu_name()}
    torch = _torch(torch_module)
    try:
        available = torch is not None and bool(torch.cuda.is_available())
    except Exception:  # a broken CUDA install reports itself as no CUDA
        available = False
    if available and torch is not None:
        index = int(torch.cuda.current_device())
        return {
            "requested": preference,
            "type": "cuda",
            "device": f"cuda:{index}",
            "name": str(torch.cuda.get_device_name(index)),
        }
    why = "torch is not installed" if torch is None else "torch.cuda.is_available() is False"
    return {
        "requested": preference,
        "type": "cpu",
        "device": "cpu",
        "name": cpu_name(),
        "note": f"no CUDA device here ({why}); ran on the CPU",
    }


def declared_preference(obj: object) -> str:
    """The ``device`` a model class, factory or instance declares in its metadata (default cpu)."""
    metadata = getattr(obj, "metadata", None)
    value = metadata.get("device") if isinstance(metadata, dict) else getattr(metadata, "device", None)
    return str(value or "cpu")


def constructor_kwargs(obj: object, kwargs: dict[str, Any], device: Mapping[str, str]) -> dict[str, Any]:
    """``kwargs`` plus ``device=<resolved>`` when ``obj``'s constructor takes ``device`` and the
    user gave none; unchanged for a CPU preference (nothing to pass)."""
    instantiated = inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict"))  # as load_model
    if device["requested"] == "cpu" or "device" in kwargs or not instantiated or not callable(obj):
        return kwargs
    try:
        parameters = inspect.signature(obj).parameters
    except (TypeError, ValueError):
        return kwargs
    return {**kwargs, "device": device["device"]} if "device" in parameters else kwargs


def synchronizer(device: Mapping[str, str], *, torch_module: ModuleType | None = None) -> Callable[[], None] | None:
    """A call that waits for the device's queued work (``torch.cuda.synchronize``), or None on the CPU."""
    if device["type"] != "cuda":
        return None
    torch = _torch(torch_module)
    if torch is None:  # a cuda device was resolved, so torch imported; checked for the type's sake
        return None
    name = device["device"]
    return lambda: torch.cuda.synchronize(name)
