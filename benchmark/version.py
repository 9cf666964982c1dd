"""The version of spbench and of its scores contract: the one place each is written.

``pyproject.toml`` reads :data:`__version__` from this file at build time (``[tool.hatch.version]``);
every module that records a version (``run.json``, ``scores.json``, the site's footer) imports it from
here, never from the package face, so no module imports :mod:`spbench` itself.
"""

from __future__ import annotations

#: The release of the spbench distribution.
__version__ = "0.1.0"

#: Version of the scores.json contract written by ``spbench score``: the ``<n>`` of its
#: ``"format": "spbench-scores/<n>"`` (``spbench.scoring.document.SCORES_FORMAT``); before that key
#: existed, scores.json said ``"schema_version": 1``, which is still read.
SCORES_SCHEMA_VERSION = 1
