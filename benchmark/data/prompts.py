"""The two questions of the paper's Grasp-LLaVA conversations (§4.3, Fig. 7).

Their own module, with no imports: the LLaVA export writes them into the training data
(:mod:`spbench.data.export`, which needs pandas) and the model asks them at inference
(``spbench.baselines.llava.model``, imported by every model process, which does not).
"""

from __future__ import annotations

__all__ = ["INFERENCE_QUESTION", "TRAIN_QUESTION"]

#: The question of every training conversation; the answer names object, size, shape, grasp type and reasoning.
TRAIN_QUESTION = "What is the suitable grasp type to grasp the object of interest?"
#: The question asked at inference; the answer is one grasp-type word.
INFERENCE_QUESTION = "In one word, tell me the suitable grasp type to grasp the object of interest"
