"""The HGN edge/cloud routing analysis (docs/protocol.md §5–7): one package.

- :mod:`~spbench.hgn.inputs`: the routing inputs checked at the boundary, the θ grid;
- :mod:`~spbench.hgn.routing`: the threshold sweep (keep the edge answer when its confidence
  exceeds θ, else offload), accuracy, offload rate and latency per θ;
- :mod:`~spbench.hgn.pareto`: Table 4 (averages over the θ grid), the Pareto front, the best
  point under a latency budget;
- :mod:`~spbench.hgn.latency`: latency models (declared device profiles, measured latencies);
- :mod:`~spbench.hgn.uui`: the User Upsetness Index and its scenarios;
- :mod:`~spbench.hgn.thresholds`: the θ grid and the selection rules;
- :mod:`~spbench.hgn.mix`: the real-world 80/20 mix (docs/protocol.md §7);
- :mod:`~spbench.hgn.result`: the whole analysis of one edge / cloud pair with
  :class:`~spbench.config.HgnConfig` (``compute_hgn`` → ``HgnResult``);
- :mod:`~spbench.hgn.summary`: the typed shape of its JSON summary (``HgnSummary``, what
  ``scores.json`` holds under ``"hgn"``);
- :mod:`~spbench.hgn.analysis`: its glue to a scored edge model (``prepare_hgn``, ``run_hgn``).

The reports (:mod:`spbench.hgn.report`, :mod:`spbench.hgn.figures`) draw the
figures and write the markdown of a computed result.
"""
