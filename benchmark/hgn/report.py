"""HGN report: the figures and report.md of a computed analysis (paper §6.4–6.7).

The analysis itself is :func:`spbench.hgn.result.compute_hgn` (an
:class:`~spbench.hgn.result.HgnResult`; options in :class:`spbench.config.HgnConfig`).
:func:`write_hgn_outputs` writes a computed result, and :func:`write_hgn_report` computes
and writes in one call (``spbench.api.score_files`` with a cloud model, i.e.
``spbench score --cloud CLOUD --latency PROFILE``, and ``spbench.api.analyse_hgn``
call them through :func:`spbench.hgn.analysis.run_hgn`).  Nothing here recomputes a
number of the analysis: the figures (:mod:`spbench.hgn.figures`) and the
markdown read them from the result.  Written atomically:

* ``routing.csv``   every sweep: calibrator × data (unseen test, seen
  validation, real-world mix) × deadline variant × θ;
* ``table4.csv``    Table 4 (metrics averaged over the θ grid) per calibrator;
* ``uui.csv``       UUI summary (min, arg-min, edge-/cloud-only, improvement
  share) plus the selected and oracle θ, per calibrator × data × variant;
* ``pareto.csv``    every (calibrator, θ) point with the Pareto front marked;
* ``penalty_sensitivity.csv`` arg-min θ and ranking over a penalty grid;
* ``mix.json``      the real-world mix's composition and headline numbers;
* figures (PNG + SVG) reproducing Figs. 17–22 and a penalty heat map;
* ``report.md``     headline numbers with bootstrap intervals.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from spbench.hgn.figures import calibrator_title as _title
from spbench.hgn.figures import hgn_figures, penalty_heatmap, save_hgn_figure
from spbench.hgn.result import HgnResult, compute_hgn
from spbench.io import prepare_output_dir, write_json_atomic, write_table_atomic, write_text_atomic
from spbench.scoring import stats
from spbench.scoring.report import chance_and_noise_lines

__all__ = ["write_hgn_outputs", "write_hgn_report"]


def _fmt(x: float | None, digits: int = 3, pct: bool = False) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{100 * x:.1f} %" if pct else f"{x:.{digits}f}"


def _iv(interval: stats.Interval, pct: bool = False, digits: int = 3) -> str:
    if pct:
        return f"{_fmt(interval.estimate, pct=True)} [{_fmt(interval.low, pct=True)}, {_fmt(interval.high, pct=True)}]"
    return interval.format(digits)


def _context_md(summary: Mapping[str, Any] | None) -> str:
    """The data's own limits, stated before the routing numbers: the two chance lines, the
    label-noise ceiling per split, and whether the data had gaze."""
    if not summary:
        return ""
    lines = ["## The data", "", f"- chance (1/K): {_fmt(summary.get('chance', float('nan')), pct=True)}"]
    lines += [
        f"- {line.split(':', 1)[0].strip()}: {line.split(':', 1)[1].strip()}"
        for line in chance_and_noise_lines(dict(summary), percent=True)
    ]
    if summary.get("focus") == "none":
        lines.append("- **no gaze**: the dataset has no gaze; the focus point was the image centre")
    return "\n".join(lines) + "\n\n"


def _report_md(res: HgnResult, figures: list[str]) -> str:
    s = res.summary
    iv = stats.Interval
    b = s["bootstrap"]
    lines = ["# HGN: edge/cloud routing and user upsetness", ""]
    lat = s["latency"]
    lines += [
        f"Latency: **{lat['name']}** ({s['latency_source']}; "
        + (
            "figures declared in a device profile, not measured here"
            if s["latency_source"] == "declared"
            else "per-sample latency_ms measured by the models"
            if s["latency_source"] == "measured"
            else "measured and declared components"
        )
        + f"). Edge {lat['edge']['mean_ms']:.1f} ms, network {lat['network']['mean_ms']:.1f} ms, "
        f"cloud {lat['cloud']['mean_ms']:.1f} ms (means); kept sample ≈ {lat['mean_kept_ms']:.1f} ms, "
        f"offloaded ≈ {lat['mean_offloaded_ms']:.1f} ms."
        + (f" Devices: edge {lat['edge_device']}, cloud {lat['cloud_device']}." if lat.get("edge_device") else ""),
        "",
        f"Intervals: 95 % percentile bootstrap, {b['n_resamples']} resamples, seed {b['seed']}, resampling "
        f"**{b['unit']}s** ({b['method']} bootstrap).  θ grid 0.00…1.00 (101 points); keep on edge iff conf > θ.",
        f"Penalties S1…S5: {', '.join(f'{p:g}' for p in s['penalties'])}.  Threshold objective: "
        f"`{s['objective']}`; **selected** = θ chosen on seen validation and applied to the reported data, "
        "**oracle** = best θ on the reported data itself (as the paper does).",
        f"Without a hard deadline as in the paper (the {s['latency_budget_ms']:g} ms figure is a budget on the "
        "mean latency), unless marked *deadline*.",
        "",
        "## Edge model: accuracy and calibration error, seen and unseen separately",
        "",
        "Calibrators are fitted on seen validation data, so *ECE seen* after calibration is in-sample; "
        "their error on unseen types is usually larger.  ECE is biased upwards under resampling, so its "
        "percentile interval can lie above the point estimate.",
        "",
        "| calibrator | accuracy seen (val) | accuracy unseen (test) | ECE seen | ECE unseen |",
        "|---|---|---|---|---|",
    ]
    for cal, sides in s["edge"].items():
        lines.append(
            f"| {_title(cal)} | {_iv(iv(**sides['seen']['accuracy']), pct=True)} | "
            f"{_iv(iv(**sides['unseen']['accuracy']), pct=True)} | "
            f"{_iv(iv(**sides['seen']['expected_calibration_error']), pct=True)} | "
            f"{_iv(iv(**sides['unseen']['expected_calibration_error']), pct=True)} |"
        )
    ca = s["cloud_accuracy"]
    lines += [
        "",
        f"Cloud model accuracy: seen {_iv(iv(**ca['seen']), pct=True)}, unseen "
        f"{_iv(iv(**ca['unseen']), pct=True)}, real-world mix {_iv(iv(**ca['mix']), pct=True)}.",
        "",
    ]
    for data, heading in (
        ("test", "Semantic projection (unseen test), §6.4–6.6"),
        ("mix", "Expected real-world performance (mix), §6.7"),
    ):
        lines += [f"## {heading}", ""]
        if data == "mix":
            m = s["mix"]
            lines += [
                f"Mix: all {m['n_seen_validation']} seen-validation samples + {m['n_unseen_test']} of "
                f"{m['n_unseen_available']} unseen-test samples (seen share {m['achieved_seen_share']:.1%}, "
                f"requested {m['requested_seen_share']:.0%}, seed {m['seed']}; "
                f"{m['n_seen_object_types']} seen and {m['n_unseen_object_types']} unseen object types). "
                + str(m["note"] or ""),
                "",
                "The mix contains every seen-validation sample, so here the *selected* θ (chosen on seen "
                "validation) is in-sample for the seen part of the mix; only its unseen part is held out.",
                "",
            ]
        pz = s["pareto"][f"{data}/no_deadline"]
        lines += [
            f"Edge only: accuracy {_fmt(pz['edge_only']['accuracy'], pct=True)}, "
            f"{pz['edge_only']['mean_latency_ms']:.1f} ms; cloud only: accuracy "
            f"{_fmt(pz['cloud_only']['accuracy'], pct=True)}, {pz['cloud_only']['mean_latency_ms']:.1f} ms.",
            "",
        ]
        best = pz["best_under_budget"]
        if best:
            # one edge reference in the whole report: the calibrator's own edge-only accuracy (θ = 0), as in
            # the table below (the Pareto file compares against the uncalibrated edge model instead)
            own_entry = s["calibrators"].get(best["calibrator"], {}).get(data, {}).get("no_deadline")
            own = own_entry["selected"].get("edge_only_accuracy") if own_entry is not None else None
            gain = best["accuracy"] - own if own is not None else best["accuracy_gain_vs_edge"]
            lines += [
                f"Best point within a mean latency of {pz['latency_budget_ms']:g} ms: HGN "
                f"with {_title(best['calibrator'])}, θ = {best['threshold']:.2f}, accuracy "
                f"{_fmt(best['accuracy'], pct=True)} ({100 * gain:+.1f} points over its edge-only "
                f"accuracy), {best['mean_latency_ms']:.1f} ms ({best['speedup_vs_cloud']:.1f}× faster than "
                "cloud only) — an oracle choice on this data.",
                "",
            ]
        lines += [
            "Gains are percentage points against the same calibrator's edge-only accuracy (θ = 0: every "
            "sample kept at the edge).",
            "",
            "| calibrator | θ | choice | HGN accuracy | gain vs edge | mean latency | speedup vs cloud | UUI | "
            "UUI drop vs edge | share of possible improvement |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for cal, per in s["calibrators"].items():
            e = per[data]["no_deadline"]
            curve = e["uui_curve"]
            for label in ("selected", "oracle"):
                it = e[label]
                if "accuracy" not in it:
                    lines.append(f"| {_title(cal)} | n/a | {label} | n/a | n/a | n/a | n/a | n/a | n/a | n/a |")
                    continue
                acc_iv = iv(**it["accuracy_interval"])
                gain_iv = iv(**it["accuracy_gain_interval"])
                uui_iv = iv(**it["uui_interval"])
                drop_iv = iv(**it["uui_drop_interval"])
                share = (
                    curve["improvement_share"]
                    if label == "oracle"
                    else (
                        (curve["edge_only"] - it["uui"]) / (curve["maximum"] - curve["minimum"])
                        if curve["maximum"] > curve["minimum"]
                        else float("nan")
                    )
                )
                lines.append(
                    f"| {_title(cal)} | {it['threshold']:.2f} | {label} | {_iv(acc_iv, pct=True)} | "
                    f"{100 * gain_iv.estimate:+.1f} [{100 * gain_iv.low:+.1f}, {100 * gain_iv.high:+.1f}] points | "
                    f"{it['mean_latency_ms']:.1f} ms | {_fmt(it['speedup_vs_cloud'], 2)}× | {_iv(uui_iv)} | "
                    f"{_iv(drop_iv)} | {_fmt(share, pct=True)} |"
                )
        lines.append("")
        for cal, per in s["calibrators"].items():
            e = per[data]["no_deadline"]
            it, curve = e["selected"], e["uui_curve"]
            if "accuracy" not in it:
                continue
            lines.append(
                f"- HGN with {_title(cal)}, selected θ = {it['threshold']:.2f}: accuracy "
                f"{_fmt(it['accuracy'], pct=True)} ({100 * it['accuracy_gain_vs_edge']:+.1f} points over edge only), "
                f"mean latency {it['mean_latency_ms']:.1f} ms ({_fmt(it['speedup_vs_cloud'], 2)}× faster than cloud "
                f"only); UUI {curve['edge_only']:.2f} (edge only) → {it['uui']:.2f}; the oracle minimum is "
                f"{curve['minimum']:.2f} at θ = {curve['argmin_threshold']:.2f} (grid range "
                f"{curve['minimum']:.2f}–{curve['maximum']:.2f})."
            )
        if "deadline" in res.variants:
            lines += ["", f"With a hard {s['deadline_ms']:g} ms deadline (late cloud answers ignored):", ""]
            for cal, per in s["calibrators"].items():
                it = per[data]["deadline"]["selected"]
                if "accuracy" in it:
                    lines.append(
                        f"- HGN with {_title(cal)}, selected θ = {it['threshold']:.2f}: accuracy "
                        f"{_fmt(it['accuracy'], pct=True)}, UUI {it['uui']:.2f}, deadline misses "
                        f"{_fmt(it['deadline_miss_rate'], pct=True)}, mean latency "
                        f"{it['mean_latency_ms']:.1f} ms."
                    )
        lines.append("")
    lines += [
        "## Files",
        "",
        "routing.csv, table4.csv, uui.csv, pareto.csv, penalty_sensitivity.csv, mix.json; "
        "figures: " + ", ".join(f for f in figures if f.endswith(".png")),
        "",
    ]
    return "\n".join(lines)


def write_hgn_report(
    out_dir: str | Path,
    *,
    force: bool = False,
    figures: bool = True,
    context: Mapping[str, Any] | None = None,
    **inputs: Any,
) -> HgnResult:
    """Compute the HGN analysis and write its tables, figures and report.md into ``out_dir``.

    ``inputs``: the keyword arguments of :func:`spbench.hgn.result.compute_hgn`
    (``sample_ids``, ``split``, ``object_type``, ``labels``, ``edge_probs``,
    ``cloud_probs`` or ``cloud_pred``, ``latency``, ``vocabulary``, ``config``,
    ``groups``).  ``context``: the edge model's score summary; its chance lines,
    label-noise ceilings and focus ("no gaze") are stated at the top of report.md.
    Returns the result; its ``summary`` (with ``"files"``) is what
    ``scores.json`` holds under ``"hgn"``.
    """
    res = compute_hgn(**inputs)
    return write_hgn_outputs(out_dir, res, list(inputs["edge_probs"]), force=force, figures=figures, context=context)


def write_hgn_outputs(
    out_dir: str | Path,
    res: HgnResult,
    calibrators: list[str],
    *,
    force: bool = False,
    figures: bool = True,
    context: Mapping[str, Any] | None = None,
) -> HgnResult:
    """Write a computed analysis into ``out_dir`` (tables, mix.json, figures, report.md)."""
    out = Path(out_dir)
    if force or not out.exists():
        prepare_output_dir(out, force=force)
    elif (out / "routing.csv").exists():
        prepare_output_dir(out, force=False)  # raises: earlier HGN results are never overwritten silently
    write_table_atomic(out / "routing.csv", res.routing)
    write_table_atomic(out / "table4.csv", res.table4)
    write_table_atomic(out / "uui.csv", res.uui)
    write_table_atomic(out / "pareto.csv", res.pareto)
    write_table_atomic(out / "penalty_sensitivity.csv", res.penalty_sensitivity)
    s = res.summary
    write_json_atomic(
        out / "mix.json",
        {
            "composition": s["mix"],
            "calibrators": {c: v["mix"] for c, v in s["calibrators"].items()},
            "edge": {c: v["mix"] for c, v in s["edge"].items()},
            "cloud_accuracy": s["cloud_accuracy"]["mix"],
            "pareto": s["pareto"].get("mix/no_deadline"),
        },
    )
    figs: list[str] = []
    if figures:
        for stem, fig in [*hgn_figures(res, calibrators), penalty_heatmap(res.penalty_sensitivity)]:
            figs += save_hgn_figure(fig, out, stem)
    title, rest = _report_md(res, figs).split("\n", 1)
    write_text_atomic(out / "report.md", f"{title}\n\n{_context_md(context)}{rest.lstrip()}")
    files = [
        "routing.csv",
        "table4.csv",
        "uui.csv",
        "pareto.csv",
        "penalty_sensitivity.csv",
        "mix.json",
        "report.md",
        *figs,
    ]
    summary = s.copy()
    summary["files"] = files
    return replace(res, summary=summary, out=out, files=tuple(files))
