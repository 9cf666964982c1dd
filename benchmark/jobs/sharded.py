"""``spbench evaluate --executor ray``: one run cut into shards that run as Ray tasks, merged and scored here.

The shards are the ordinary command ``spbench evaluate … --shard i/n`` (:func:`spbench.jobs.executors.evaluate_on_ray`);
once every shard finished, the merged run folder is scored with :func:`spbench.api.score_merged_run`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from spbench.api import ScoreResult, score_merged_run
from spbench.config import DEFAULT_VOCABULARY, DataConfig, ScoreConfig, ShardConfig
from spbench.errors import InvalidInputError
from spbench.jobs.executors import evaluate_on_ray, parse_executor
from spbench.tables.samples import load_samples
from spbench.vocabulary import Vocabulary


def evaluate_on_executor(
    config: ShardConfig,
    data: DataConfig,
    args: Sequence[str],
    out: str | Path,
    *,
    shard: tuple[int, int] | None = None,
    overwrite: bool = False,
    score: ScoreConfig | None = ScoreConfig(),
    truth: str | Path | None = None,
    vocabulary: str | Path | Vocabulary | None = None,
    figures: bool = True,
    echo: Callable[[str], None] = print,
) -> ScoreResult | None:
    """Evaluate ``spbench evaluate ARGS`` in ``config.shards`` Ray tasks into ``out`` and score the merged
    run (None: ``score`` is None, or there is no ground truth).  ``data``: the samples the arguments
    name, loaded (a built-in dataset rendered) here once before the tasks start; ``args``: the
    command's arguments less ``--out``, ``--shard`` and the scoring options; ``overwrite`` discards
    earlier shard runs; ``vocabulary``: the one the run is scored with (None: v1)."""
    spec = parse_executor(config.executor)
    load_samples(data, vocabulary)
    if shard is not None:
        raise InvalidInputError("--shard i/n runs one shard here; with --executor ray use --shards N instead")
    evaluate_on_ray(
        spec,
        list(args),
        Path(out),
        shards=config.shards,
        cpus_per_shard=config.cpus_per_shard,
        gpus_per_shard=config.gpus_per_shard,
        force=overwrite,
        echo=echo,
    )
    echo(f"merged {config.shards} shards into {Path(out) / 'predictions.parquet'}")
    if score is None:
        return None
    scored_with = vocabulary if vocabulary is not None else DEFAULT_VOCABULARY
    return score_merged_run(out, score, truth=truth, vocabulary=scored_with, figures=figures)
