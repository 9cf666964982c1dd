"""Imports sit at the top of a module; a function-local one says why it is lazy (tools/lazy_imports.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("lazy_imports", ROOT / "tools" / "lazy_imports.py")
assert _spec is not None and _spec.loader is not None
lazy_imports = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lazy_imports)


def test_every_function_local_import_says_why(capsys):
    status = lazy_imports.main([])
    assert status == 0, "function-local imports without a '# lazy:' reason:\n" + capsys.readouterr().out


def test_the_check_finds_an_unexplained_import(tmp_path):
    source = tmp_path / "m.py"
    source.write_text(
        "def a():\n"
        "    import json\n"  # no reason: reported
        "    return json\n"
        "\n"
        "def b():\n"
        "    # lazy: an optional extra\n"
        "    import yaml\n"
        "    from PIL import Image\n"  # the same run of imports: covered by the comment above it
        "    return yaml, Image\n"
        "\n"
        "def c():\n"
        "    import torch  # lazy: the models extra\n"
        "    if torch:\n"
        "        import os\n"  # in a branch, no reason: reported
        "    return torch\n"
    )
    assert [n for n, _ in lazy_imports.unexplained(source)] == [2, 14]
