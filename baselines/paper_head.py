"""The paper's classifier head (Fig. 10) on top of any image backbone.

Grasp-ViT and Grasp-CLIP put "a fully connected classifier head composed of
three layers with 768, 256, and 13 neurons, each with ReLU activations" on
their backbone (§5.1.2): the backbone's D-dimensional embedding (768 for
ViT-B) -> 256 -> K, ReLU between, dropout before each linear layer (§6.1 uses
dropout as a structural regulariser).  Grasp-EffNet uses the same head on
EfficientNet-Lite0's 1280-d pooled features.
"""

from __future__ import annotations

import torch
from torch import nn

#: Width of the hidden layer (Fig. 10).
HIDDEN = 256


class PaperHead(nn.Module):
    """``Dropout(p) -> Linear(D, 256) -> ReLU -> Dropout(p) -> Linear(256, K)``."""

    def __init__(self, in_features: int, n_classes: int, *, hidden: int = HIDDEN, dropout: float = 0.2):
        super().__init__()
        if not 0.0 <= float(dropout) < 1.0:
            raise ValueError(f"dropout {dropout}; expected 0 <= dropout < 1")
        self.net = nn.Sequential(
            nn.Dropout(float(dropout)),
            nn.Linear(int(in_features), int(hidden)),
            nn.ReLU(inplace=True),
            nn.Dropout(float(dropout)),
            nn.Linear(int(hidden), int(n_classes)),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.net(z)
        return out


class PaperClassifier(nn.Module):
    """A backbone returning (B, D) embeddings followed by :class:`PaperHead`.

    ``forward`` gives logits; ``embed_and_classify`` gives (embedding, logits),
    the embedding being what ``predict`` returns as ``features``.
    """

    def __init__(self, backbone: nn.Module, in_features: int, n_classes: int, *, dropout: float = 0.2):
        super().__init__()
        self.backbone = backbone
        self.head = PaperHead(in_features, n_classes, dropout=dropout)

    def embed_and_classify(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.backbone(x)
        if isinstance(z, (tuple, list)):  # some towers return (pooled, tokens)
            z = z[0]
        z = z.float()
        logits: torch.Tensor = self.head(z)
        return z, logits

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.embed_and_classify(x)[1]


def parameter_counts(module: nn.Module) -> tuple[int, int]:
    """(total, trainable) parameter counts."""
    total = sum(p.numel() for p in module.parameters())
    trainable = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return int(total), int(trainable)
