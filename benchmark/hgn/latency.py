"""Latency model of the HGN edge/cloud controller (docs/protocol.md §5).

A kept sample costs ``L_E`` (edge compute); an offloaded one costs
``L_E + L_net + L_C`` (edge compute, network round trip, cloud compute), all
in milliseconds.  Each component is one of

* a scalar (every sample costs the same),
* a per-sample array (measured, e.g. the ``latency_ms`` column of a
  predictions table),
* a declared distribution: ``{"mean": m, "std": s}`` (log-normal with that
  mean and standard deviation, so it never goes negative) or
  ``{"percentiles": {50: a, 95: b, ...}}`` (piecewise-linear quantile
  function through the given points, clamped at the outermost ones).

Distributions are turned into per-sample latencies by drawing once with a
fixed seed; the same draws are reused for every calibrator and threshold so
that comparisons between them are not blurred by sampling noise.

A device profile (YAML) declares the three components for named hardware::

    name: paper
    source: declared
    deadline_ms: 150
    edge:    {device: "Jetson Orin NX 16GB", model: "Grasp-CLIP+", latency_ms: {mean: 25, std: 3}}
    network: {description: "50 ms round trip", latency_ms: 50}
    cloud:   {device: "NVIDIA A100", model: "Grasp-LLaVA", latency_ms: 181}

The pure part of this module works on numbers; :func:`load_profile` is the
thin I/O shell.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict, TypeVar, Unpack, cast

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError

__all__ = [
    "LatencyComponent",
    "LatencyModel",
    "load_profile",
    "profile_from_dict",
    "as_latency_array",
    "effective_latency",
]

_KINDS = ("scalar", "samples", "lognormal", "percentiles")
_T = TypeVar("_T")


def as_latency_array(value: ArrayLike | None, n: int, *, name: str) -> NDArray[np.float64]:
    """A scalar or (n,) array of milliseconds as a float64 (n,) array, checked
    to be finite and non-negative (None reads as NaN, so it is reported as not finite)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InvalidInputError(f"{name}: expected a scalar or one latency per sample ({n},), found shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0))
    if bad.size:
        raise InvalidInputError(
            f"{name}: latencies must be finite and non-negative milliseconds; sample rows "
            f"{bad[:5].tolist()} ({bad.size} in total) hold {arr[bad[:5]].tolist()}"
        )
    return arr


def _given(value: _T | None, component: LatencyComponent) -> _T:
    """A field its kind requires (``__post_init__`` checked it); never None here."""
    if value is None:
        raise InvalidInputError(
            f"latency component {component.description or component.kind!r}: a field of its kind is missing"
        )
    return value


@dataclass(frozen=True)
class LatencyComponent:
    """One latency term in milliseconds: a scalar, measured samples or a
    declared distribution.  ``source`` is ``"measured"`` or ``"declared"``."""

    kind: str
    value: float | None = None
    samples: NDArray[np.float64] | None = field(default=None, repr=False)
    mean_ms: float | None = None
    std_ms: float | None = None
    percentiles: tuple[tuple[float, float], ...] | None = None
    source: str = "declared"
    description: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise InvalidInputError(f"latency component: unknown kind {self.kind!r}; expected one of {_KINDS}")
        name = self.description or "latency"
        if self.kind == "scalar":
            as_latency_array(self.value, 1, name=name)
        elif self.kind == "samples":
            arr = np.asarray(self.samples, dtype=np.float64)
            as_latency_array(arr, arr.size, name=name)
        elif self.kind == "lognormal":
            if self.mean_ms is None or self.std_ms is None or not self.mean_ms > 0 or self.std_ms < 0:
                raise InvalidInputError(
                    f"{name}: a declared distribution needs mean > 0 and std >= 0 milliseconds, "
                    f"found mean={self.mean_ms}, std={self.std_ms}"
                )
        elif self.kind == "percentiles":
            pts = self.percentiles or ()
            qs = np.array([p for p, _ in pts], dtype=float)
            vs = np.array([v for _, v in pts], dtype=float)
            if len(pts) < 1 or np.any((qs < 0) | (qs > 100)) or np.any(np.diff(qs) <= 0):
                raise InvalidInputError(
                    f"{name}: percentiles must be increasing numbers in [0, 100], found {qs.tolist()}"
                )
            if np.any(vs < 0) or np.any(np.diff(vs) < 0):
                raise InvalidInputError(
                    f"{name}: percentile latencies must be non-negative and non-decreasing, found {vs.tolist()}"
                )

    # -- constructors ---------------------------------------------------------------------------
    @classmethod
    def scalar(cls, ms: float, *, source: str = "declared", description: str = "") -> LatencyComponent:
        return cls("scalar", value=float(ms), source=source, description=description)

    @classmethod
    def measured(cls, samples: ArrayLike, *, description: str = "") -> LatencyComponent:
        return cls("samples", samples=np.asarray(samples, dtype=np.float64), source="measured", description=description)

    @classmethod
    def from_spec(cls, spec: object, *, source: str = "declared", description: str = "") -> LatencyComponent:
        """Build from a profile entry: a number, ``{mean, std}``, ``{percentiles: {q: ms}}``,
        or a list of numbers (samples)."""
        if isinstance(spec, bool):
            raise InvalidInputError(f"{description}: latency_ms must be a number or mapping, found {spec!r}")
        if isinstance(spec, (int, float)):
            return cls.scalar(spec, source=source, description=description)
        if isinstance(spec, (list, tuple)):
            return cls("samples", samples=np.asarray(spec, dtype=float), source=source, description=description)
        if isinstance(spec, Mapping):
            keys = set(spec)
            if "percentiles" in keys:
                pts = spec["percentiles"]
                if not isinstance(pts, Mapping):
                    raise InvalidInputError(f"{description}: percentiles must map percentile → ms")
                items = tuple(sorted((float(q), float(v)) for q, v in pts.items()))
                return cls("percentiles", percentiles=items, source=source, description=description)
            if "mean" in keys:
                unknown = keys - {"mean", "std"}
                if unknown:
                    raise InvalidInputError(f"{description}: unknown latency keys {sorted(unknown)}")
                std = float(spec.get("std", 0.0))
                if std == 0.0:
                    return cls.scalar(spec["mean"], source=source, description=description)
                return cls("lognormal", mean_ms=float(spec["mean"]), std_ms=std, source=source, description=description)
        raise InvalidInputError(
            f"{description}: latency_ms must be a number, a list, {{mean, std}} or {{percentiles: {{q: ms}}}}; "
            f"found {spec!r}"
        )

    # -- numbers --------------------------------------------------------------------------------
    def mean(self) -> float:
        """Expected latency in ms (for percentiles: the mean of the piecewise-linear quantile function)."""
        if self.kind == "scalar":
            return float(_given(self.value, self))
        if self.kind == "samples":
            return float(np.mean(_given(self.samples, self)))
        if self.kind == "lognormal":
            return float(_given(self.mean_ms, self))
        u = np.linspace(0, 1, 10001)
        return float(np.mean(self._quantile(u)))

    def _quantile(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        points = _given(self.percentiles, self)
        qs = np.array([p for p, _ in points], dtype=np.float64) / 100.0
        vs = np.array([v for _, v in points], dtype=np.float64)
        quantiles: NDArray[np.float64] = np.interp(u, qs, vs)  # clamped outside the declared range
        return quantiles

    def sample(self, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """``n`` per-sample latencies (ms, float64).  Measured samples must have
        exactly ``n`` values (they are aligned with the rows)."""
        if self.kind == "scalar":
            return np.full(n, float(_given(self.value, self)))
        if self.kind == "samples":
            return as_latency_array(self.samples, n, name=self.description or "measured latency")
        if self.kind == "lognormal":
            mean_ms, std_ms = _given(self.mean_ms, self), _given(self.std_ms, self)
            sigma2 = np.log1p((std_ms / mean_ms) ** 2)
            mu = np.log(mean_ms) - sigma2 / 2.0
            return rng.lognormal(mu, np.sqrt(sigma2), size=n)
        return self._quantile(rng.random(n))

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (for reports)."""
        d: dict[str, Any] = {"kind": self.kind, "source": self.source, "mean_ms": self.mean()}
        if self.description:
            d["description"] = self.description
        if self.kind == "lognormal":
            d["std_ms"] = self.std_ms
        if self.kind == "percentiles":
            d["percentiles"] = {f"{q:g}": v for q, v in _given(self.percentiles, self)}
        if self.kind == "samples":
            d["n"] = int(np.size(_given(self.samples, self)))
        return d


class _ModelOptions(TypedDict, total=False):
    """The optional fields of :class:`LatencyModel`, as :meth:`LatencyModel.constant` passes them on."""

    name: str
    deadline_ms: float | None
    notes: str
    edge_device: str
    cloud_device: str


@dataclass(frozen=True)
class LatencyModel:
    """Edge compute, network round trip and cloud compute latency (ms).

    ``deadline_ms``: the pre-shaping deadline declared with the profile, or
    None.  ``name`` and ``notes`` describe where the figures come from.
    """

    edge: LatencyComponent
    network: LatencyComponent
    cloud: LatencyComponent
    name: str = "latency"
    deadline_ms: float | None = None
    notes: str = ""
    edge_device: str = ""
    cloud_device: str = ""

    @property
    def source(self) -> str:
        """``"measured"``, ``"declared"`` or ``"mixed"``."""
        sources = {self.edge.source, self.network.source, self.cloud.source}
        return sources.pop() if len(sources) == 1 else "mixed"

    @classmethod
    def constant(cls, edge_ms: float, network_ms: float, cloud_ms: float, **kw: Unpack[_ModelOptions]) -> LatencyModel:
        """Scalars for every component (declared)."""
        return cls(
            LatencyComponent.scalar(edge_ms, description="edge"),
            LatencyComponent.scalar(network_ms, description="network"),
            LatencyComponent.scalar(cloud_ms, description="cloud"),
            **kw,
        )

    @classmethod
    def measured(
        cls,
        edge_latency_ms: ArrayLike,
        cloud_latency_ms: ArrayLike,
        network_ms: ArrayLike = 0.0,
        *,
        name: str = "measured",
        deadline_ms: float | None = None,
    ) -> LatencyModel:
        """From per-sample ``latency_ms`` columns of the edge and cloud predictions.
        ``network_ms`` is a scalar (declared) or per-sample array (measured)."""
        net = (
            LatencyComponent.scalar(cast(float, network_ms), description="network")  # a scalar: ndim 0
            if np.ndim(network_ms) == 0
            else LatencyComponent.measured(network_ms, description="network")
        )
        return cls(
            LatencyComponent.measured(edge_latency_ms, description="edge latency_ms"),
            net,
            LatencyComponent.measured(cloud_latency_ms, description="cloud latency_ms"),
            name=name,
            deadline_ms=deadline_ms,
        )

    def per_sample(self, n: int, seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(edge_ms, network_ms, cloud_ms)``, each (n,) float64, drawn once with ``seed``."""
        rng = np.random.default_rng(seed)
        return self.edge.sample(n, rng), self.network.sample(n, rng), self.cloud.sample(n, rng)

    def describe(self) -> dict[str, Any]:
        """JSON-ready description of the profile (for reports)."""
        return {
            "name": self.name,
            "source": self.source,
            "edge_device": self.edge_device,
            "cloud_device": self.cloud_device,
            "deadline_ms": self.deadline_ms,
            "notes": self.notes,
            "edge": self.edge.describe(),
            "network": self.network.describe(),
            "cloud": self.cloud.describe(),
            "mean_kept_ms": self.edge.mean(),
            "mean_offloaded_ms": self.edge.mean() + self.network.mean() + self.cloud.mean(),
        }


def effective_latency(
    edge_ms: ArrayLike, network_ms: ArrayLike, cloud_ms: ArrayLike, deadline_ms: float | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Per-sample latency if kept, if offloaded, and whether an offloaded
    sample's cloud answer would miss the deadline.

    With a deadline D, a cloud answer later than D is ignored and the edge
    prediction stands; the controller has waited until D before committing,
    so such a sample costs D milliseconds (not the full round trip).
    Returns ``(kept_ms, offloaded_ms, late)``.
    """
    kept = np.asarray(edge_ms, dtype=np.float64)
    full = kept + np.asarray(network_ms, dtype=np.float64) + np.asarray(cloud_ms, dtype=np.float64)
    if deadline_ms is None:
        return kept, full, np.zeros(kept.shape, dtype=bool)
    if not np.isfinite(deadline_ms) or deadline_ms < 0:
        raise InvalidInputError(f"deadline_ms must be a non-negative number of milliseconds, found {deadline_ms}")
    late = full > deadline_ms
    # A late answer is waited for until D, but never less than the edge's own time.
    offl = np.where(late, np.maximum(float(deadline_ms), kept), full)
    return kept, offl, late


def profile_from_dict(data: object, *, source_name: str = "profile") -> LatencyModel:
    """Build a :class:`LatencyModel` from a parsed profile (see the module docstring)."""
    if not isinstance(data, Mapping):
        raise InvalidInputError(f"{source_name}: expected a mapping with edge, network and cloud entries")
    allowed = {"name", "description", "source", "deadline_ms", "edge", "network", "cloud", "notes"}
    unknown = set(data) - allowed
    if unknown:
        raise InvalidInputError(f"{source_name}: unknown keys {sorted(unknown)}; allowed are {sorted(allowed)}")
    source = str(data.get("source", "declared"))
    if source not in ("declared", "measured"):
        raise InvalidInputError(f"{source_name}: source must be 'declared' or 'measured', found {source!r}")
    comps: dict[str, LatencyComponent] = {}
    devices: dict[str, str] = {}
    for part in ("edge", "network", "cloud"):
        entry = data.get(part)
        if entry is None:
            raise InvalidInputError(f"{source_name}: missing '{part}' entry (with latency_ms)")
        if isinstance(entry, Mapping):
            if "latency_ms" not in entry:
                raise InvalidInputError(f"{source_name}: '{part}' lacks latency_ms")
            spec = entry["latency_ms"]
            label = " / ".join(str(entry[k]) for k in ("device", "model", "description") if entry.get(k))
        else:
            spec, label = entry, ""
        devices[part] = label
        comps[part] = LatencyComponent.from_spec(
            spec, source=source, description=f"{source_name}: {part}" + (f" ({label})" if label else "")
        )
    deadline = data.get("deadline_ms")
    if deadline is not None:
        deadline = float(deadline)
        if not np.isfinite(deadline) or deadline < 0:
            raise InvalidInputError(f"{source_name}: deadline_ms must be a non-negative number, found {deadline}")
    return LatencyModel(
        edge=comps["edge"],
        network=comps["network"],
        cloud=comps["cloud"],
        name=str(data.get("name", source_name)),
        deadline_ms=deadline,
        notes=str(data.get("notes", data.get("description", ""))).strip(),
        edge_device=devices["edge"],
        cloud_device=devices["cloud"],
    )


#: Device profiles shipped with the package (``benchmark/profiles/<name>.yaml``).
BUILTIN_PROFILES = ("paper",)


def builtin_profile_path(name: str) -> Path:
    """Path of a built-in profile such as ``"paper"``."""
    return Path(__file__).resolve().parents[1] / "profiles" / f"{name}.yaml"  # benchmark/profiles


def load_profile(path: str | Path) -> LatencyModel:
    """Read a device profile YAML, or a built-in one by name (``"paper"``).

    The I/O shell around :func:`profile_from_dict`.
    """
    # a built-in profile is named by its name, not its install path (which is machine-specific and would leak
    # into every pair.json and scores.json made with it)
    source_name = f"built-in profile {str(path)!r}" if str(path) in BUILTIN_PROFILES else str(path)
    if str(path) in BUILTIN_PROFILES:
        path = builtin_profile_path(str(path))
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(
            f"{path}: latency profile not found; pass a YAML file or a built-in profile name "
            f"({', '.join(BUILTIN_PROFILES)})"
        )
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise InvalidInputError(f"{path}: cannot parse latency profile ({exc})") from None
    return profile_from_dict(data, source_name=source_name)
