"""The typed, frozen options of the library's four jobs, with their defaults in one place.

``ScoreConfig`` (scoring one predictions table), ``HgnConfig`` (the HGN
routing / UUI analysis), ``RunConfig`` (running a model plugin) and
``LeaderboardConfig`` (building the site).  The CLI's option defaults, the
pipeline and :mod:`spbench.api` all read them from here; each validates
itself on construction, so a bad value fails before any work starts.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError
from spbench.wording import audience

#: The threshold objectives of the HGN analysis (:func:`spbench.hgn.thresholds.choose_threshold`).
OBJECTIVES = ("min_uui", "max_accuracy")
#: The paper's UUI penalties of scenarios S1..S5 (:mod:`spbench.hgn.uui`).
DEFAULT_PENALTIES = (0.0, 1.0, 5.0, 6.0, 7.0)


def check_penalties(penalties: ArrayLike) -> NDArray[np.float64]:
    """Five finite penalties (S1..S5) as float64 (5,)."""
    p = np.asarray(penalties, dtype=np.float64)
    if p.shape != (5,) or not np.all(np.isfinite(p)):
        raise InvalidInputError(
            f"penalties: expected five finite numbers for S1..S5 (default {DEFAULT_PENALTIES}), found {penalties!r}"
        )
    return p


__all__ = [
    "BOOTSTRAP_UNITS",
    "DEFAULT_CALIBRATORS",
    "DEFAULT_DATASET",
    "DEFAULT_SITE",
    "DEFAULT_SIZE",
    "DEFAULT_SPLIT",
    "DEFAULT_SUBMISSIONS",
    "DEFAULT_VOCABULARY",
    "DataConfig",
    "HgnConfig",
    "LeaderboardConfig",
    "RunConfig",
    "ScoreConfig",
    "ShardConfig",
]

#: The dataset used when neither samples nor a dataset is named.
DEFAULT_DATASET = "graspsynth-v1"
#: The frozen split of a dataset when none is named.
DEFAULT_SPLIT = "seed0"
#: The GraspSynth size when none is named.
DEFAULT_SIZE = "small"
#: The grasp vocabulary when none is named.
DEFAULT_VOCABULARY = "v1"
#: The folder of leaderboard submissions, and the site built from them, when none is named.
DEFAULT_SUBMISSIONS = Path("submissions")
DEFAULT_SITE = Path("site")

#: Calibrators applied by default, by their ``spbench.scoring.calibration.CALIBRATORS`` names.
DEFAULT_CALIBRATORS: tuple[str, ...] = ("temperature", "dirichlet", "density_aware")

#: What the bootstrap resamples: object types (cluster bootstrap, docs/protocol.md §8) or single samples.
BOOTSTRAP_UNITS: tuple[str, ...] = ("object", "sample")


def _check_bootstrap(n_resamples: int, bootstrap_unit: str) -> None:
    if bootstrap_unit not in BOOTSTRAP_UNITS:
        raise InvalidInputError(
            f"bootstrap unit {bootstrap_unit!r}: expected 'object' (resample object types) or 'sample'"
        )
    if n_resamples < 1:
        raise InvalidInputError(f"--bootstrap must be at least 1; got {n_resamples}")


@dataclass(frozen=True)
class ScoreConfig:
    """Options of one scoring run (all recorded in scores.json)."""

    n_bins: int = 10
    calibrators: tuple[str, ...] = DEFAULT_CALIBRATORS
    n_resamples: int = 1000
    seed: int = 0
    bootstrap_unit: str = "object"  # "object" (cluster bootstrap, docs/protocol.md §8) or "sample"
    confidence: float = 0.95

    def __post_init__(self) -> None:
        _check_bootstrap(self.n_resamples, self.bootstrap_unit)
        if self.n_bins < 1:
            raise InvalidInputError(f"--bins must be at least 1; got {self.n_bins}")


@dataclass(frozen=True)
class HgnConfig:
    """Options of the HGN routing / UUI analysis (docs/protocol.md §5-§7), in milliseconds where timed.

    ``deadline_ms``: pre-shaping deadline (None: only the no-deadline variant);
    ``penalties``: UUI penalties of S1..S5; ``objective``: how the selected θ
    is chosen on validation data; ``latency_budget_ms``: the budget of
    ``max_accuracy`` and of the Pareto summary (None: the deadline, else
    :attr:`FALLBACK_BUDGET_MS`); ``mix_seen_share``: share of seen samples in
    the real-world mix; ``network_ms``: round trip added to measured latencies;
    ``n_resamples`` / ``seed`` / ``bootstrap_unit``: the intervals;
    ``n_bins``: ECE bins of the edge-only calibration error.
    """

    deadline_ms: float | None = field(
        default=150.0,
        metadata={"help": "Pre-shaping deadline in ms: later cloud answers are ignored (with --cloud)."},
    )
    penalties: tuple[float, ...] = field(
        default=DEFAULT_PENALTIES,
        metadata={"help": "UUI penalties of scenarios S1..S5 (docs/protocol.md §6), comma-separated."},
    )
    objective: str = field(
        default="min_uui", metadata={"help": "How the 'selected' threshold is chosen on validation data."}
    )
    latency_budget_ms: float | None = None
    mix_seen_share: float = field(
        default=0.8,
        metadata={"help": "Share of seen-validation samples in the real-world mix (docs/protocol.md §7)."},
    )
    network_ms: float = field(
        default=50.0,
        metadata={"help": "Network round trip in ms added to measured edge/cloud latencies (declared)."},
    )
    n_resamples: int = 1000
    seed: int = 0
    bootstrap_unit: str = "object"
    n_bins: int = 10

    #: Latency budget when neither ``latency_budget_ms`` nor ``deadline_ms`` is given.
    FALLBACK_BUDGET_MS: ClassVar[float] = 150.0

    def __post_init__(self) -> None:
        check_penalties(self.penalties)
        object.__setattr__(self, "penalties", tuple(float(p) for p in self.penalties))
        if self.objective not in OBJECTIVES:
            raise InvalidInputError(f"--objective {self.objective!r}: expected one of {', '.join(OBJECTIVES)}")
        for name, value in (
            ("--deadline", self.deadline_ms),
            ("--latency-budget", self.latency_budget_ms),
            ("--network-ms", self.network_ms),
        ):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise InvalidInputError(f"{name} must be a non-negative number of milliseconds; got {value}")
        if not 0.0 < self.mix_seen_share < 1.0:
            raise InvalidInputError(f"--mix-seen-share must lie in (0, 1); got {self.mix_seen_share}")
        _check_bootstrap(self.n_resamples, self.bootstrap_unit)
        if self.n_bins < 1:
            raise InvalidInputError(f"--bins must be at least 1; got {self.n_bins}")

    @property
    def budget_ms(self) -> float:
        """The latency budget in force: ``latency_budget_ms``, else the deadline, else 150 ms."""
        if self.latency_budget_ms is not None:
            return float(self.latency_budget_ms)
        return float(self.deadline_ms if self.deadline_ms is not None else self.FALLBACK_BUDGET_MS)


@dataclass(frozen=True)
class RunConfig:
    """How a model plugin is run (``spbench evaluate``); timeouts in seconds, None for no limit."""

    splits: tuple[str, ...] = field(
        default=("val", "test"), metadata={"help": "Splits to predict (comma-separated; add train if wanted)."}
    )
    batch_size: int = field(default=32, metadata={"help": "Samples per predict() call."})
    timeout: float | None = field(
        default=300.0, metadata={"help": "Seconds one batch may take before the model is stopped (0: no limit)."}
    )
    load_timeout: float | None = field(
        default=900.0, metadata={"help": "Seconds the model may take to import and construct (0: no limit)."}
    )
    fit_timeout: float | None = field(
        default=3600.0,
        metadata={"help": "Seconds fit(train, val) may take before the model is stopped (0: no limit)."},
    )
    allow_network: bool = False
    seed: int = field(default=0, metadata={"help": "Seed of python/numpy/torch in the model."})
    fit: bool = True
    latency_samples: int = field(
        default=50, metadata={"help": "Samples timed one by one (batch 1) for latency.json; 0 skips."}
    )
    latency_threads: int = field(
        default=1, metadata={"help": "CPU threads while timing latency (BLAS/OpenMP/torch pinned)."}
    )
    image_cache: bool = field(
        default=True,
        metadata={
            "help": "Decode the images once into a cache ($SPBENCH_CACHE/image-cache, default "
            "~/.cache/spbench) that the model process slices per batch; same predictions either way."
        },
    )
    #: progress bars here and in the model process (False also silences the model's libraries)
    progress: bool = True
    limits: tuple[str, ...] = field(
        default=(),
        metadata={
            "help": "Cap on the model process, KEY=VALUE: memory=8G, processes=N, cpu=SECONDS, file=1G, "
            "features=N (0: no cap); repeatable [default: $SPBENCH_LIMITS, else memory: the machine's, "
            "processes 2048, cpu 7 days, file 4G, features 16384] (docs/plugins.md, threat model)."
        },
    )

    def __post_init__(self) -> None:
        unknown = [s for s in self.splits if s not in ("train", "val", "test")]
        if not self.splits or unknown:
            raise InvalidInputError(f"splits {self.splits!r}: expected a non-empty subset of val, test, train")
        if self.batch_size < 1:
            raise InvalidInputError(f"--batch-size must be at least 1; got {self.batch_size}")
        if self.latency_samples < 0:
            raise InvalidInputError(f"--latency-samples must be 0 or more; got {self.latency_samples}")


@dataclass(frozen=True)
class LeaderboardConfig:
    """How the static site is built: replace an earlier site (``overwrite``), where the frozen splits are,
    whether invalid entries are left out (``exclude_invalid``, listed on the index) instead of refused,
    and the source repository the pages link to (``repository_url``).

    ``force``: the old name of ``overwrite``, deprecated (a DeprecationWarning; still honoured)."""

    overwrite: bool = False
    splits_dir: Path | None = None
    #: processes that re-score the entries (None: $SPBENCH_JOBS, else the CPUs available)
    jobs: int | None = None
    exclude_invalid: bool = False
    force: bool | None = None
    #: the source repository (http/https) the pages link to: a header link, and a bundled baseline's
    #: source as ``repository_url/blob/HEAD/<module>`` (None: no link, the module named as text)
    repository_url: str | None = None
    #: the maintainer's reproduction ledger (None: leaderboard/reproductions.json of the toolkit)
    ledger: Path | None = None

    def __post_init__(self) -> None:
        if self.force is not None:
            warnings.warn(
                "LeaderboardConfig(force=...) is deprecated; use overwrite=...", DeprecationWarning, stacklevel=3
            )
            object.__setattr__(self, "overwrite", self.overwrite or self.force)


#: The sides of a frozen split, in their canonical order.
SPLIT_SIDES = ("train", "val", "test")


@dataclass(frozen=True)
class DataConfig:
    """Where the samples of a run come from (``spbench evaluate``'s data options): one of a built-in
    ``dataset`` (default GraspSynth v1) with its frozen ``split``, a real-data ``manifest`` (with its
    grasp-name ``mapping`` and the frozen ``split`` as a file or seed, or the manifest's own
    ``split_column``), a ``samples`` table, or an ``hf_dataset`` export of GraspSynth.

    ``size`` / ``appearance``: GraspSynth's (with ``hf_dataset``, None: the export's; a value given is
    checked against it); ``generate``: render a missing built-in dataset.
    """

    dataset: str | None = None
    split: str = DEFAULT_SPLIT
    size: str | None = DEFAULT_SIZE
    appearance: str | None = "fixed"
    manifest: Path | None = None
    mapping: Path | None = None
    split_column: str | None = None
    samples: Path | None = None
    hf_dataset: Path | None = None
    generate: bool = True

    def __post_init__(self) -> None:
        given = [n for n, v in (("manifest", self.manifest), ("samples", self.samples)) if v]
        if self.hf_dataset is not None and (self.dataset or given):
            raise InvalidInputError(
                f"pass one of {_opt('dataset')}, {_opt('manifest')}, {_opt('samples')} or {_opt('hf_dataset')}"
            )
        if self.hf_dataset is not None and (self.mapping or self.split_column):
            raise InvalidInputError(
                f"{_opt('mapping')} and {_opt('split_column')} go with {_opt('manifest')}, not {_opt('hf_dataset')}"
            )
        if len(given) > 1 or (given and self.dataset):
            raise InvalidInputError(f"pass one of {_opt('dataset')}, {_opt('manifest')} or {_opt('samples')}")
        if (self.mapping or self.split_column) and not self.manifest:
            raise InvalidInputError(f"{_opt('mapping')} and {_opt('split_column')} go with {_opt('manifest')}")
        if (self.appearance or "fixed") != "fixed" and given:
            raise InvalidInputError(
                f"{_opt('appearance')} goes with a built-in dataset, not with {_opt('manifest')} or {_opt('samples')}"
            )


def _opt(name: str) -> str:
    """``--split-column`` in a command, ``DataConfig(split_column=...)`` in an API call (:mod:`spbench.wording`)."""
    return f"DataConfig({name}=...)" if audience() == "python" else "--" + name.replace("_", "-")


@dataclass(frozen=True)
class ShardConfig:
    """How ``spbench evaluate --executor ray`` cuts a run into Ray tasks (docs/scaling.md)."""

    executor: str = field(
        default="local",
        metadata={
            "help": "local, or ray[:ADDRESS]: --shards tasks on a Ray cluster, each running this command "
            "with --shard i/n into OUT/shards/i, then merged into OUT (docs/scaling.md)."
        },
    )
    shards: int = field(default=2, metadata={"help": "With --executor ray: shards (tasks) to cut the work into."})
    cpus_per_shard: float = field(default=1.0, metadata={"help": "With --executor ray: CPUs each shard task declares."})
    gpus_per_shard: float = field(
        default=0.0,
        metadata={"help": "With --executor ray: GPUs each shard task declares (Ray sets CUDA_VISIBLE_DEVICES)."},
    )
