"""The HGN edge/cloud routing analysis (PROTOCOL §5–7): one package.

- :mod:`~benchmark.hgn.routing`: the threshold sweep (keep the edge answer when its confidence
  exceeds θ, else offload), accuracy, offload rate and latency per θ, the Pareto front;
- :mod:`~benchmark.hgn.latency`: latency models (declared device profiles, measured latencies);
- :mod:`~benchmark.hgn.uui`: the User Upsetness Index and its scenarios;
- :mod:`~benchmark.hgn.thresholds`: the θ grid and the selection rules;
- :mod:`~benchmark.hgn.mix`: the real-world 80/20 mix (PROTOCOL §7);
- :mod:`~benchmark.hgn.analysis`: the analysis of one edge / cloud pair with
  :class:`~benchmark.config.HgnConfig` (``prepare_hgn``, ``run_hgn``).

The reports (:mod:`benchmark.reports.hgn`) draw the figures and write the markdown; the old
module paths (``benchmark.routing``, ``benchmark.reports.hgn_bridge``, ...) remain as aliases.
"""
