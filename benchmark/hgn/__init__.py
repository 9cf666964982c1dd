"""The HGN edge/cloud routing analysis (PROTOCOL §5–7): one package.

- :mod:`~benchmark.hgn.inputs`: the routing inputs checked at the boundary, the θ grid;
- :mod:`~benchmark.hgn.routing`: the threshold sweep (keep the edge answer when its confidence
  exceeds θ, else offload), accuracy, offload rate and latency per θ;
- :mod:`~benchmark.hgn.pareto`: Table 4 (averages over the θ grid), the Pareto front, the best
  point under a latency budget;
- :mod:`~benchmark.hgn.latency`: latency models (declared device profiles, measured latencies);
- :mod:`~benchmark.hgn.uui`: the User Upsetness Index and its scenarios;
- :mod:`~benchmark.hgn.thresholds`: the θ grid and the selection rules;
- :mod:`~benchmark.hgn.mix`: the real-world 80/20 mix (PROTOCOL §7);
- :mod:`~benchmark.hgn.result`: the whole analysis of one edge / cloud pair with
  :class:`~benchmark.config.HgnConfig` (``compute_hgn`` → ``HgnResult``);
- :mod:`~benchmark.hgn.summary`: the typed shape of its JSON summary (``HgnSummary``, what
  ``scores.json`` holds under ``"hgn"``);
- :mod:`~benchmark.hgn.analysis`: its glue to a scored edge model (``prepare_hgn``, ``run_hgn``).

The reports (:mod:`benchmark.reports.hgn`, :mod:`benchmark.reports.hgn_figures`) draw the
figures and write the markdown of a computed result; the old module paths
(``benchmark.routing``, ``benchmark.reports.hgn_bridge``, ...) remain as aliases, and
``benchmark.reports.hgn.compute_hgn`` / ``.HgnResult`` as re-exports.
"""
