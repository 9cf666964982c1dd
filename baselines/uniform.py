"""uniform: the chance reference (docs/protocol.md §1), probability 1/K for every grasp type.

Tie-broken to the first class: every row is a K-way tie, and the prediction
is the argmax with the lowest index on ties (docs/protocol.md §3), so its accuracy is
the share of the vocabulary's *first* grasp type in a split, not 1/K.  On an
unbalanced split that can read as better than chance (0.274 against 1/K =
0.200 on one real set); compare it with the second chance line every report
prints, the train split's majority-class rate.  It is kept (rather than
replaced by a class-prior model) because its probabilities are the reference
for calibration and routing and the committed leaderboard numbers rest on it;
its confidence is perfectly 1/K and its accuracy is wrong on any unbalanced
split.  It has no ``fit``, so it cannot learn a run's vocabulary: pass it with
``-o vocabulary=FILE`` (a name or a file; compared by content).
"""

from __future__ import annotations

from spbench.baselines.common import uniform_probs
from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import load_vocabulary


class UniformModel(GraspModel):
    """Probability 1/K for each of the vocabulary's K grasp types; no training, no features."""

    metadata = ModelMetadata(
        name="uniform",
        version="1.0.0",
        parameters=0,
        total_parameters=0,
        pretraining="none",
        training_budget="none (no training)",
        roles=("edge",),
        input_resolution=(16, 16),
        uses_focus_point=False,
        latency_source="measured",
        description="chance reference: probability 1/K for every grasp type (ties go to the first class)",
    )

    #: what each option means (``spbench models list --details``)
    OPTIONS = {"vocabulary": "the vocabulary whose K grasp types get 1/K each: a name or a file"}

    def __init__(self, vocabulary: str = "v1"):
        self.n_classes = load_vocabulary(vocabulary).n_classes
        if vocabulary != "v1":
            self.metadata = self.metadata.model_copy(update={"vocabulary": str(vocabulary)})

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=uniform_probs(len(batch), self.n_classes))
