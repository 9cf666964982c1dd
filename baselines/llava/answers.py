"""From a LLaVA answer to the run's vocabulary: text matching and class probabilities.

Pure functions (no torch): :func:`parse_answer` maps a free-text answer onto a
class index (or None), :func:`class_probs` turns per-class log-likelihoods into
probabilities.

Matching is by phrase, after :func:`normalise` (lower case, ``_``/``-`` and
punctuation to spaces).  A class is named by its id (``tip_pinch``), its
display name, its Feix taxonomy name (:data:`FEIX_NAMES`), the synonyms of its
Feix number (:data:`SYNONYMS`), or its Feix number (``Feix 24``, ``#24``,
``grasp 24``, or an answer that is only the number).  Longer phrases win over
their parts (``lateral tripod`` is not ``tripod``); when the answer says
``grasp type is X`` (the training answers end that way) only the text after the
last such phrase counts.  An answer naming no class, two different ones, or a
Feix grasp the vocabulary lacks (``palmar pinch`` is not ``pinch``) is unparsed
(None).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from spbench.vocabulary import Vocabulary

#: The 33 grasps of the Feix GRASP taxonomy (Feix et al. 2016), by number.
FEIX_NAMES = {
    1: "Large diameter",
    2: "Small diameter",
    3: "Medium wrap",
    4: "Adducted thumb",
    5: "Light tool",
    6: "Prismatic 4 finger",
    7: "Prismatic 3 finger",
    8: "Prismatic 2 finger",
    9: "Palmar pinch",
    10: "Power disk",
    11: "Power sphere",
    12: "Precision disk",
    13: "Precision sphere",
    14: "Tripod",
    15: "Fixed hook",
    16: "Lateral",
    17: "Index finger extension",
    18: "Extension type",
    19: "Distal type",
    20: "Writing tripod",
    21: "Tripod variation",
    22: "Parallel extension",
    23: "Adduction grip",
    24: "Tip pinch",
    25: "Lateral tripod",
    26: "Sphere 4 finger",
    27: "Quadpod",
    28: "Sphere 3 finger",
    29: "Stick",
    30: "Palmar",
    31: "Ring",
    32: "Ventral",
    33: "Inferior pincer",
}

#: Other names of a Feix grasp that an answer may use (only unambiguous ones; normalised form).
SYNONYMS = {
    1: ("large wrap", "large cylindrical grasp", "large cylinder grasp"),
    2: ("small wrap", "small cylindrical grasp", "small cylinder grasp"),
    3: ("medium diameter",),
    10: ("power disc",),
    11: ("spherical grasp", "spherical power grasp", "power spherical", "ball grasp"),
    12: ("precision disc",),
    13: ("spherical precision", "precision spherical"),
    14: ("precision tripod", "three finger pinch", "three jaw chuck"),
    16: ("lateral pinch", "key pinch", "key grip", "lateral grasp"),
    17: ("index extension", "index finger pointing"),
    20: ("pen grip", "pencil grip", "writing grip"),
    22: ("parallel", "flat grasp"),
    24: ("pinch", "fingertip pinch", "tip to tip pinch", "pincer", "pincer grasp"),
    25: ("lateral tripod grasp",),
}

_FEIX_NUMBER = re.compile(r"(?<![a-z0-9])(?:feix|grasp|type|number|no|#)\s*(?:number|no|#)?\s*(\d{1,2})(?![0-9])")
_TAIL = re.compile(r"grasp type is\b")


def normalise(text: str) -> str:
    """Lower case; ``_``, ``-`` and punctuation become spaces (``#`` stays); single spaces."""
    text = str(text).lower().replace("_", " ").replace("-", " ")
    text = re.sub(r"[^a-z0-9#\s]", " ", text)
    return " ".join(text.split())


@dataclass(frozen=True)
class Answer:
    """A parsed answer: the class index (None when unparsed) and how it was found."""

    index: int | None
    how: str  # "name", "feix", "none", "ambiguous" or "outside"

    @property
    def parsed(self) -> bool:
        return self.index is not None


#: Class index of a phrase naming a Feix grasp that the vocabulary lacks.
OUTSIDE = -1


def phrases(vocabulary: Vocabulary) -> dict[str, int]:
    """Normalised phrase -> class index (ids, display names, Feix names, synonyms), or :data:`OUTSIDE`.

    Names of Feix grasps the vocabulary lacks map to OUTSIDE (multi-word ones and ``quadpod``
    only: single words such as ``ring`` or ``stick`` are too common), so that ``key pinch`` is
    not read as ``pinch`` when lateral pinch is missing.  A phrase that two classes claim
    (possible in a custom vocabulary) is dropped: it names neither.
    """
    claims: dict[str, set[int]] = {}
    for k, g in enumerate(vocabulary.grasp_types):
        for p in (g.id, g.display_name, FEIX_NAMES.get(g.feix, ""), *SYNONYMS.get(g.feix, ())):
            if normalise(p):
                claims.setdefault(normalise(p), set()).add(k)
    own = {g.feix for g in vocabulary.grasp_types}
    for feix, name in FEIX_NAMES.items():
        if feix in own:
            continue
        for p in (name, *SYNONYMS.get(feix, ())):
            p = normalise(p)
            if p not in claims and (" " in p or p == "quadpod"):
                claims[p] = {OUTSIDE}
    return {p: next(iter(ks)) for p, ks in claims.items() if len(ks) == 1}


def parse_answer(text: str, vocabulary: Vocabulary) -> Answer:
    """The class an answer names (see the module docstring), or ``Answer(None, how)`` with how
    ``none`` (no grasp named), ``ambiguous`` (two) or ``outside`` (a Feix grasp the vocabulary lacks)."""
    words = normalise(text)
    tails = list(_TAIL.finditer(words))
    if tails:
        words = words[tails[-1].end() :].strip()
    found: list[tuple[int, int]] = []  # (position, class)
    taken = [False] * len(words)
    table = phrases(vocabulary)
    for phrase in sorted(table, key=len, reverse=True):
        for m in re.finditer(rf"(?<![a-z0-9]){re.escape(phrase)}(?![a-z0-9])", words):
            if not any(taken[m.start() : m.end()]):
                taken[m.start() : m.end()] = [True] * (m.end() - m.start())
                found.append((m.start(), table[phrase]))
    classes = {k for _, k in found}
    if classes == {OUTSIDE}:
        return Answer(None, "outside")
    if len(classes) == 1:
        return Answer(classes.pop(), "name")
    if len(classes) > 1:
        return Answer(None, "ambiguous")
    feix_to_class = {g.feix: k for k, g in enumerate(vocabulary.grasp_types)}
    numbers = [int(m.group(1)) for m in _FEIX_NUMBER.finditer(words)]
    if words.isdigit():
        numbers = [int(words)]
    hits = {feix_to_class[n] for n in numbers if n in feix_to_class}
    if len(hits) == 1:
        return Answer(hits.pop(), "feix")
    if len(hits) > 1:
        return Answer(None, "ambiguous")
    return Answer(None, "outside" if any(1 <= n <= 33 for n in numbers) else "none")


def class_probs(log_likelihood: np.ndarray) -> np.ndarray:
    """Softmax over classes of (N, K) log-likelihoods (natural log): (N, K) float64, rows sum to 1.

    ``log_likelihood[i, k]`` is log P(name_k | prompt_i), the sum of the log-probabilities of
    the tokens of class k's name after sample i's prompt; the softmax renormalises those
    sequence probabilities over the K names.
    """
    z = np.asarray(log_likelihood, dtype=np.float64)
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    probs: np.ndarray = e / e.sum(axis=1, keepdims=True)
    return probs
