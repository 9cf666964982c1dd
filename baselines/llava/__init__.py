"""Grasp-LLaVA, the paper's cloud model (§4): the plugin, answer parsing, the tiny test model, LoRA.

- :mod:`baselines.llava.model`: the ``grasp-llava`` / ``grasp-llava-plus`` plugins;
- :mod:`baselines.llava.answers`: answer text -> vocabulary class, log-likelihoods -> probabilities;
- :mod:`baselines.llava.tiny`: a tiny random LLaVA saved like a real checkpoint (tests);
- :mod:`baselines.llava.finetune`: the LoRA recipe of Table 1 (``python -m baselines.llava.finetune``).

Nothing here imports torch at package import.
"""
