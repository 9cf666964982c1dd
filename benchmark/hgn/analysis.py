"""Glue between a scored edge model and the HGN analysis: align the cloud model's
predictions with the scored rows, build the latency model, call
:func:`spbench.hgn.result.compute_hgn` (and, with an output folder,
:func:`spbench.hgn.report.write_hgn_outputs`).  The options are
a :class:`spbench.config.HgnConfig`."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from spbench.config import HgnConfig
from spbench.errors import InvalidInputError, InvalidPredictionsError, describe_ids
from spbench.hgn.latency import LatencyComponent, LatencyModel, load_profile
from spbench.hgn.report import write_hgn_outputs
from spbench.hgn.result import HgnResult, compute_hgn
from spbench.scoring.score import ScoreResult
from spbench.system.timing import read_latency
from spbench.tables.predictions import Predictions
from spbench.vocabulary import Vocabulary
from spbench.wording import option


def parse_penalties(text: str) -> tuple[float, ...]:
    """``"0,1,5,6,7"`` → five floats (S1…S5)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InvalidInputError(f"--penalties {text!r}: expected five numbers for S1..S5, e.g. 0,1,5,6,7") from None
    if len(values) != 5:
        raise InvalidInputError(f"--penalties {text!r}: expected five numbers for S1..S5, found {len(values)}")
    return values


def align_cloud(
    cloud: Predictions, sample_ids: NDArray[np.str_], *, source: str, known_ids: Iterable[str] | None = None
) -> Predictions:
    """Rows of ``cloud`` in the order of ``sample_ids``; every one must be present, and
    no cloud row may name a sample outside ``known_ids`` (the whole truth table;
    default ``sample_ids``), as for the edge predictions."""
    position = {sid: i for i, sid in enumerate(cloud.sample_ids)}
    missing = [sid for sid in sample_ids if sid not in position]
    known = set(sample_ids if known_ids is None else known_ids)
    extra = [sid for sid in cloud.sample_ids if sid not in known]
    problems: list[str] = []
    if missing:
        problems.append(
            f"{source}: the cloud predictions lack samples {describe_ids(missing)} scored for the edge "
            "model; both must cover the same seen-validation and unseen-test samples"
        )
    if extra:
        problems.append(
            f"{source}: the cloud predictions hold samples {describe_ids(extra)} that are not in the "
            "ground truth (other split or dataset?)"
        )
    if problems:
        raise InvalidPredictionsError(problems)
    return cloud.take(np.fromiter((position[s] for s in sample_ids), dtype=np.int64, count=len(sample_ids)))


def _run_latency(predictions_path: Path | None) -> NDArray[np.float64] | None:
    """The batch-1 latencies ``spbench evaluate`` measured beside a predictions file, or None."""
    if predictions_path is None:
        return None
    candidate = Path(predictions_path).parent / "latency.json"
    if not candidate.is_file():
        return None
    raw: NDArray[np.float64] = read_latency(candidate)["raw_ms"]
    return raw if raw.size else None


def latency_model(
    latency: str | Path | None,
    edge: Predictions,
    cloud: Predictions,
    config: HgnConfig,
    *,
    edge_path: Path | None = None,
    cloud_path: Path | None = None,
) -> LatencyModel:
    """The latency model of the routing analysis.

    ``latency`` is a profile YAML or a built-in profile name (declared), or
    ``"measured"`` / None: the per-sample ``latency_ms`` columns of both
    prediction files, else the ``latency.json`` that ``spbench evaluate``
    wrote beside each (batch-1 timings on this machine), with the network
    round trip declared as ``config.network_ms``.
    """
    if latency is not None and str(latency) != "measured":
        return load_profile(latency)
    if edge.latency_ms is not None and cloud.latency_ms is not None:
        return LatencyModel.measured(
            edge.latency_ms,
            cloud.latency_ms,
            config.network_ms,
            name="measured latency_ms columns",
            deadline_ms=config.deadline_ms,
        )
    edge_raw, cloud_raw = _run_latency(edge_path), _run_latency(cloud_path)
    if edge_raw is not None and cloud_raw is not None:

        def empirical(raw: NDArray[np.float64], description: str) -> LatencyComponent:
            # the timed samples are fewer than the scored ones: use their empirical
            # quantile function (every 5th percentile) as the distribution to draw from
            qs = np.arange(0, 101, 5, dtype=np.float64)
            points = tuple(zip(qs.tolist(), np.percentile(raw, qs).tolist()))
            return LatencyComponent("percentiles", percentiles=points, source="measured", description=description)

        return LatencyModel(
            empirical(edge_raw, "edge: latency.json (batch 1, this machine)"),
            LatencyComponent.scalar(config.network_ms, description="network round trip (declared)"),
            empirical(cloud_raw, "cloud: latency.json (batch 1, this machine)"),
            name="measured here (spbench evaluate latency.json)",
            deadline_ms=config.deadline_ms,
            notes=f"edge and cloud compute measured on this machine; network {config.network_ms:g} ms declared",
        )
    raise InvalidInputError(
        f"the routing analysis needs latencies: pass {option('latency_profile')} (a declared device profile, "
        f"e.g. the built-in `{option('latency_paper')}`), or give both prediction files a latency_ms column, or "
        "score run folders of `spbench evaluate` (their latency.json is used)"
    )


def prepare_hgn(
    result: ScoreResult,
    cloud: Predictions,
    *,
    latency: str | Path | None,
    config: HgnConfig,
    source: str,
    edge_path: Path | None = None,
    cloud_path: Path | None = None,
    known_ids: Iterable[str] | None = None,
) -> tuple[Predictions, LatencyModel]:
    """Validate the routing inputs before anything is written: (aligned cloud, latency model)."""
    cloud = align_cloud(cloud, result.truth.sample_ids, source=source, known_ids=known_ids)
    return cloud, latency_model(latency, result.predictions, cloud, config, edge_path=edge_path, cloud_path=cloud_path)


def run_hgn(
    out_dir: Path | None,
    result: ScoreResult,
    cloud: Predictions,
    latency: LatencyModel,
    vocabulary: Vocabulary,
    *,
    config: HgnConfig,
    make_figures: bool = True,
    force: bool = True,
) -> HgnResult:
    """The HGN analysis of a scored edge model; with ``out_dir``, its outputs are written there.

    ``cloud`` and ``latency`` come from :func:`prepare_hgn`.  The result's
    ``summary`` is what scores.json holds under ``"hgn"``.
    """
    truth = result.truth
    res = compute_hgn(
        sample_ids=truth.sample_ids,
        split=truth.split,
        object_type=truth.object_type,
        labels=truth.labels,
        edge_probs=result.probs,
        cloud_probs=cloud.probs.astype(np.float64),
        latency=latency,
        vocabulary=vocabulary,
        config=config,
        groups=truth.groups,
    )
    if out_dir is None:
        return res
    return write_hgn_outputs(
        out_dir, res, list(result.probs), force=force, figures=make_figures, context=result.summary
    )
