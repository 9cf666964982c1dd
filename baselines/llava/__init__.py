"""Grasp-LLaVA, the paper's cloud model (§4): the plugin, answer parsing, the tiny test model, LoRA.

- :mod:`spbench.baselines.llava.model`: the ``grasp-llava`` / ``grasp-llava-plus`` plugins;
- :mod:`spbench.baselines.llava.answers`: answer text -> vocabulary class, log-likelihoods -> probabilities;
- :mod:`spbench.baselines.llava.tiny`: a tiny random LLaVA saved like a real checkpoint (tests);
- :mod:`spbench.baselines.llava.finetune`: the LoRA recipe of Table 1 (``python -m spbench.baselines.llava.finetune``).

Nothing here imports torch at package import.
"""
