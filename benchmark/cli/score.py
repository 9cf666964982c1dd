"""``spbench score``: every per-model number of the protocol from a predictions file."""

from __future__ import annotations

from pathlib import Path

import click

from benchmark.errors import InvalidInputError


def _split_list(value: str) -> tuple[str, ...]:
    if value.strip().lower() in ("", "none"):
        return ()
    return tuple(v.strip() for v in value.split(",") if v.strip())


def load_truth(truth_path, dataset, split, size, vocabulary, *, truth_split: bool = False):
    """Ground truth from a file, or from a dataset plus a frozen split; returns (truth, split_info).

    ``truth_split``: with a truth file, ``split`` is the frozen split file it was cut
    from; it is verified, compared with the truth row by row, and its hash recorded.
    """
    from benchmark.truth import read_truth, truth_from_frame

    if truth_path and dataset:
        raise InvalidInputError("pass either --truth FILE or --dataset NAME --split SPLIT, not both")
    if truth_path and truth_split:
        return _truth_with_split(truth_path, split, vocabulary)
    if truth_path:
        return read_truth(truth_path, vocabulary), None
    if not dataset:
        raise InvalidInputError(
            "no ground truth: pass --truth FILE (columns sample_id, split, object_type, grasp_type) "
            "or --dataset graspsynth-v1 --split seed0")
    try:
        from benchmark import datasets
    except ImportError:  # the dataset glue is optional in a minimal install
        raise InvalidInputError("--dataset needs benchmark.datasets, which is not available") from None
    frame = datasets.truth_table(dataset, split, size=size)
    info = {"dataset": dataset, "split": split, "size": size,
            "split_name": frame.attrs.get("split_name"), "split_hash": frame.attrs.get("split_hash"),
            "dataset_version": frame.attrs.get("dataset_version")}
    return truth_from_frame(frame, vocabulary, source=f"{dataset}/{size}/{split}"), info


def _truth_with_split(truth_path, split, vocabulary):
    from benchmark.errors import SplitMismatchError
    from benchmark.predictions import read_table
    from benchmark.splits import load_split, resolve_split_path, split_hash, split_table
    from benchmark.truth import truth_from_frame

    path = resolve_split_path(split)
    loaded = load_split(path)
    frame = read_table(truth_path, kind="ground-truth", error=InvalidInputError)
    truth = truth_from_frame(frame, vocabulary, source=str(truth_path))
    expected = split_table(loaded).set_index("sample_id")
    got = frame.assign(sample_id=frame["sample_id"].astype(str)).set_index("sample_id")
    cols = ["split", "object_type", "grasp_type"]
    if set(got.index) != set(expected.index) or not (
            got.loc[expected.index, cols].astype(str).to_numpy() == expected[cols].astype(str).to_numpy()).all():
        raise SplitMismatchError(f"{truth_path}: the ground truth is not the one of split {path} (other samples, "
                                 "sides or labels); score it without --split or against the right split")
    info = {"split": str(path), "split_name": loaded.name, "split_hash": split_hash(loaded),
            "dataset": loaded.dataset, "dataset_version": loaded.dataset_version}
    return truth, info


@click.command("score")
@click.argument("predictions", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--truth", "truth_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Ground-truth table (CSV/Parquet: sample_id, split, object_type, grasp_type).")
@click.option("--dataset", help="Dataset name instead of --truth, e.g. graspsynth-v1.")
@click.option("--split", "split_name", default="seed0", show_default=True,
              help="Frozen split of --dataset (a name such as seed0, or a split file); with --truth, the frozen "
                   "split file the truth was cut from (checked against it; the scores carry its hash).")
@click.option("--size", default="small", show_default=True, help="Dataset size of --dataset.")
@click.option("--vocabulary", default="v1", show_default=True,
              help="Grasp vocabulary: a built-in name or a JSON/YAML file.")
@click.option("--bins", "n_bins", type=int, default=10, show_default=True,
              help="Equal-width confidence bins for ECE/MCE and reliability diagrams.")
@click.option("--calibrators", default="temperature,dirichlet,density_aware", show_default=True,
              help="Comma-separated calibrators fitted on the seen validation split ('none' for none).")
@click.option("--bootstrap", "n_resamples", type=int, default=1000, show_default=True,
              help="Bootstrap resamples for the 95% intervals.")
@click.option("--bootstrap-unit", type=click.Choice(["object", "sample"]), default="object",
              show_default=True, help="Resample object types (cluster bootstrap) or single samples.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap.")
@click.option("--cloud", "cloud_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Cloud model predictions: adds the HGN routing / UUI analysis.")
@click.option("--latency", "latency_path",
              help="Latencies for --cloud: a device profile YAML, a built-in profile ('paper': Jetson Orin NX "
                   "edge, A100 cloud, 50 ms round trip; declared), or 'measured' (latency_ms columns, else the "
                   "latency.json of `spbench evaluate` runs) [default: measured].")
@click.option("--deadline", "deadline_ms", type=float, default=150.0, show_default=True,
              help="Pre-shaping deadline in ms: later cloud answers are ignored (with --cloud).")
@click.option("--penalties", default="0,1,5,6,7", show_default=True,
              help="UUI penalties of scenarios S1..S5 (PROTOCOL §6), comma-separated.")
@click.option("--objective", type=click.Choice(["min_uui", "max_accuracy"]), default="min_uui",
              show_default=True, help="How the 'selected' threshold is chosen on validation data.")
@click.option("--latency-budget", "latency_budget_ms", type=float,
              help="Mean-latency budget in ms for --objective max_accuracy (and the budget point of the "
                   "Pareto summary) [default: the deadline].")
@click.option("--mix-seen-share", type=float, default=0.8, show_default=True,
              help="Share of seen-validation samples in the real-world mix (PROTOCOL §7).")
@click.option("--network-ms", type=float, default=50.0, show_default=True,
              help="Network round trip in ms added to measured edge/cloud latencies (declared).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Output directory [default: <predictions stem>-scores beside the file].")
@click.option("--force", is_flag=True, help="Overwrite the result files of an existing --out.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG/SVG figures.")
def score(predictions, truth_path, dataset, split_name, size, vocabulary, n_bins, calibrators,
          n_resamples, bootstrap_unit, seed, cloud_path, latency_path, deadline_ms, penalties, objective,
          latency_budget_ms, mix_seen_share, network_ms, out_dir, force, no_figures):
    """Score PREDICTIONS (CSV or Parquet) against ground truth.

    Writes scores.json (conventional and semantic-projection accuracy with
    bootstrap intervals, ECE/MCE/Brier/NLL raw and after each calibrator, on
    the seen and unseen sides), reliability.csv, confusion tables, fitted
    calibrators and figures (PNG and SVG).
    """
    from benchmark.io import prepare_output_dir
    from benchmark.predictions import read_predictions
    from benchmark.scoring import ScoreConfig
    from benchmark.scoring import score as run_score
    from benchmark.vocabulary import load_vocabulary

    vocab = load_vocabulary(vocabulary)
    config = ScoreConfig(n_bins=n_bins, calibrators=_split_list(calibrators), n_resamples=n_resamples,
                         seed=seed, bootstrap_unit=bootstrap_unit)
    if latency_path and not cloud_path:
        raise InvalidInputError("--latency needs --cloud CLOUD_PREDICTIONS")
    # validate every input before anything is written
    # --split given with --truth (on the command line, or a non-default value from ctx.invoke)
    source = click.get_current_context().get_parameter_source("split_name")
    given = source == click.core.ParameterSource.COMMANDLINE or split_name != "seed0"
    truth, split_info = load_truth(truth_path, dataset, split_name, size, vocab, truth_split=given)
    preds = read_predictions(predictions, vocab)
    cloud = read_predictions(cloud_path, vocab) if cloud_path else None
    out_dir = out_dir or predictions.with_name(predictions.name.split(".")[0] + "-scores")
    created = not Path(out_dir).exists()
    out = prepare_output_dir(out_dir, force=force)  # checked before minutes of scoring, not after
    try:
        _score_into(out, predictions, preds, truth, split_info, cloud, cloud_path, vocab, config, latency_path,
                    deadline_ms, penalties, objective, latency_budget_ms, mix_seen_share, network_ms,
                    no_figures, run_score)
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # nothing was written: leave no empty folder behind
        raise


def _score_into(out, predictions, preds, truth, split_info, cloud, cloud_path, vocab, config, latency_path,
                deadline_ms, penalties, objective, latency_budget_ms, mix_seen_share, network_ms, no_figures,
                run_score) -> None:
    from benchmark.io import recording
    from benchmark.reports.scores import previous_outputs, remove_stale, summary_text, write_score_outputs

    result = run_score(preds, truth, vocab, config, source=str(predictions))
    result.summary["predictions"] = str(predictions)
    if split_info:
        result.summary["split"] = split_info
    hgn_inputs = None
    if cloud is not None:
        from benchmark.reports.hgn_bridge import HgnOptions, parse_penalties, prepare_hgn, run_hgn

        options = HgnOptions(deadline_ms=deadline_ms, penalties=parse_penalties(penalties), objective=objective,
                             latency_budget_ms=latency_budget_ms, mix_seen_share=mix_seen_share,
                             network_ms=network_ms)
        hgn_inputs = prepare_hgn(result, cloud, latency=latency_path, options=options, source=str(cloud_path),
                                 edge_path=predictions, cloud_path=cloud_path, known_ids=truth.sample_ids)
    previous = previous_outputs(out)
    with recording(out) as record:
        if hgn_inputs is not None:
            result.summary["hgn"] = run_hgn(out, result, *hgn_inputs, vocab, options=options,
                                            config=config, make_figures=not no_figures)
        write_score_outputs(out, result, vocab, make_figures=not no_figures, record=record)
    removed, kept = remove_stale(out, previous, record.files)
    for rel in kept:
        click.echo(f"note: kept {out / rel}: an earlier run wrote it, but it has changed since, so it is not "
                   "removed", err=True)
    click.echo(summary_text(result.summary))
    click.echo(f"wrote {out}/scores.json" + ("" if no_figures else " and figures")
               + (f"; removed {len(removed)} files of the earlier run" if removed else ""))
