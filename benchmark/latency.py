"""Moved to :mod:`benchmark.hgn.latency` (issue 12: the HGN code in one package).

This name stays importable for user code: it is the same module object (``sys.modules``
alias), so attributes set on it reach the code that uses them.
"""

import sys

from benchmark.hgn import latency as _moved

sys.modules[__name__] = _moved
