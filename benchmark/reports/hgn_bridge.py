"""Glue between ``spbench score`` and the HGN report: align the cloud model's
predictions with the scored rows, build the latency model, call
``benchmark.reports.hgn.write_hgn_report``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.errors import InvalidInputError, InvalidPredictionsError, describe_ids
from benchmark.predictions import Predictions
from benchmark.scoring import ScoreConfig, ScoreResult
from benchmark.vocabulary import Vocabulary


@dataclass(frozen=True)
class HgnOptions:
    """The routing analysis' parameters from the command line, validated up front."""

    deadline_ms: float | None = 150.0
    penalties: tuple[float, ...] = (0.0, 1.0, 5.0, 6.0, 7.0)
    objective: str = "min_uui"
    latency_budget_ms: float | None = None
    mix_seen_share: float = 0.8
    network_ms: float = 50.0

    def __post_init__(self) -> None:
        from benchmark.thresholds import OBJECTIVES
        from benchmark.uui import check_penalties

        check_penalties(self.penalties)
        if self.objective not in OBJECTIVES:
            raise InvalidInputError(f"--objective {self.objective!r}: expected one of {', '.join(OBJECTIVES)}")
        for name, value in (("--deadline", self.deadline_ms), ("--latency-budget", self.latency_budget_ms),
                            ("--network-ms", self.network_ms)):
            if value is not None and not (np.isfinite(value) and value >= 0):
                raise InvalidInputError(f"{name} must be a non-negative number of milliseconds; got {value}")
        if not 0.0 < self.mix_seen_share < 1.0:
            raise InvalidInputError(f"--mix-seen-share must lie in (0, 1); got {self.mix_seen_share}")


def parse_penalties(text: str) -> tuple[float, ...]:
    """``"0,1,5,6,7"`` → five floats (S1…S5)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InvalidInputError(f"--penalties {text!r}: expected five numbers for S1..S5, e.g. 0,1,5,6,7") from None
    if len(values) != 5:
        raise InvalidInputError(f"--penalties {text!r}: expected five numbers for S1..S5, found {len(values)}")
    return values


def align_cloud(cloud: Predictions, sample_ids: np.ndarray, *, source: str, known_ids=None) -> Predictions:
    """Rows of ``cloud`` in the order of ``sample_ids``; every one must be present, and
    no cloud row may name a sample outside ``known_ids`` (the whole truth table;
    default ``sample_ids``), as for the edge predictions."""
    position = {sid: i for i, sid in enumerate(cloud.sample_ids)}
    missing = [sid for sid in sample_ids if sid not in position]
    known = set(sample_ids if known_ids is None else known_ids)
    extra = [sid for sid in cloud.sample_ids if sid not in known]
    problems = []
    if missing:
        problems.append(
            f"{source}: the cloud predictions lack samples {describe_ids(missing)} scored for the edge "
            "model; both must cover the same seen-validation and unseen-test samples")
    if extra:
        problems.append(
            f"{source}: the cloud predictions hold samples {describe_ids(extra)} that are not in the "
            "ground truth (other split or dataset?)")
    if problems:
        raise InvalidPredictionsError(problems)
    return cloud.take(np.fromiter((position[s] for s in sample_ids), dtype=np.int64, count=len(sample_ids)))


def _run_latency(predictions_path: Path | None):
    """The batch-1 latencies ``spbench evaluate`` measured beside a predictions file, or None."""
    if predictions_path is None:
        return None
    candidate = Path(predictions_path).parent / "latency.json"
    if not candidate.is_file():
        return None
    from benchmark.latency_measure import read_latency

    raw = read_latency(candidate)["raw_ms"]
    return raw if raw.size else None


def latency_model(latency: str | Path | None, edge: Predictions, cloud: Predictions, options: HgnOptions, *,
                  edge_path: Path | None = None, cloud_path: Path | None = None):
    """The latency model of the routing analysis.

    ``latency`` is a profile YAML or a built-in profile name (declared), or
    ``"measured"`` / None: the per-sample ``latency_ms`` columns of both
    prediction files, else the ``latency.json`` that ``spbench evaluate``
    wrote beside each (batch-1 timings on this machine), with the network
    round trip declared as ``options.network_ms``.
    """
    from benchmark.latency import LatencyComponent, LatencyModel, load_profile

    if latency is not None and str(latency) != "measured":
        return load_profile(latency)
    if edge.latency_ms is not None and cloud.latency_ms is not None:
        return LatencyModel.measured(edge.latency_ms, cloud.latency_ms, options.network_ms,
                                     name="measured latency_ms columns", deadline_ms=options.deadline_ms)
    edge_raw, cloud_raw = _run_latency(edge_path), _run_latency(cloud_path)
    if edge_raw is not None and cloud_raw is not None:
        def empirical(raw, description):
            # the timed samples are fewer than the scored ones: use their empirical
            # quantile function (every 5th percentile) as the distribution to draw from
            qs = np.arange(0, 101, 5, dtype=np.float64)
            points = tuple(zip(qs.tolist(), np.percentile(raw, qs).tolist()))
            return LatencyComponent("percentiles", percentiles=points, source="measured", description=description)

        return LatencyModel(
            empirical(edge_raw, "edge: latency.json (batch 1, this machine)"),
            LatencyComponent.scalar(options.network_ms, description="network round trip (declared)"),
            empirical(cloud_raw, "cloud: latency.json (batch 1, this machine)"),
            name="measured here (spbench evaluate latency.json)", deadline_ms=options.deadline_ms,
            notes=f"edge and cloud compute measured on this machine; network {options.network_ms:g} ms declared")
    raise InvalidInputError(
        "the routing analysis needs latencies: pass --latency PROFILE.yaml (a declared device profile, "
        "e.g. the built-in `--latency paper`), or give both prediction files a latency_ms column, or score "
        "run folders of `spbench evaluate` (their latency.json is used)")


def prepare_hgn(result: ScoreResult, cloud: Predictions, *, latency: str | Path | None, options: HgnOptions,
                source: str, edge_path: Path | None = None, cloud_path: Path | None = None, known_ids=None):
    """Validate the routing inputs before anything is written: (aligned cloud, latency model)."""
    cloud = align_cloud(cloud, result.truth.sample_ids, source=source, known_ids=known_ids)
    return cloud, latency_model(latency, result.predictions, cloud, options, edge_path=edge_path,
                                cloud_path=cloud_path)


def run_hgn(out_dir: Path, result: ScoreResult, cloud: Predictions, latency, vocabulary: Vocabulary, *,
            options: HgnOptions, config: ScoreConfig, make_figures: bool = True) -> dict:
    """Write the HGN routing / UUI outputs into ``out_dir``; return the summary for scores.json.

    ``cloud`` and ``latency`` come from :func:`prepare_hgn`.
    """
    from benchmark.reports.hgn import write_hgn_report

    truth = result.truth
    return write_hgn_report(
        out_dir,
        sample_ids=truth.sample_ids,
        split=truth.split,
        object_type=truth.object_type,
        labels=truth.labels,
        edge_probs=result.probs,
        cloud_probs=cloud.probs.astype(np.float64),
        latency=latency,
        vocabulary=vocabulary,
        deadline_ms=options.deadline_ms,
        penalties=options.penalties,
        objective=options.objective,
        latency_budget_ms=options.latency_budget_ms,
        mix_seen_share=options.mix_seen_share,
        n_resamples=config.n_resamples,
        seed=config.seed,
        bootstrap_unit=config.bootstrap_unit,
        figures=make_figures,
        force=True,
        context=result.summary,
        groups=truth.groups,
    )
