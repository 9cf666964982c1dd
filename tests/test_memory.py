"""spbench.system.memory: malloc settings applied only where the user has not chosen their own."""

from __future__ import annotations

import subprocess
import sys

import pytest

from spbench.system import memory

CHECK = "from spbench.system.memory import tune_malloc; print(tune_malloc())"


def _run(env_extra: dict, monkeypatch) -> str:
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    env.pop("SPBENCH_MALLOC", None)
    env.update(env_extra)
    return subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, env=env).stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_applied_on_glibc_unless_the_user_chose(monkeypatch):
    assert _run({}, monkeypatch) == "True"
    assert _run({"MALLOC_ARENA_MAX": "2"}, monkeypatch) == "False"
    assert _run({"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=0"}, monkeypatch) == "False"
    assert _run({"SPBENCH_MALLOC": "default"}, monkeypatch) == "False"


def test_the_values_fit_what_glibc_and_mallopt_take():
    for _, value in memory._MALLOPT:
        assert 0 < value < 2**31  # mallopt's value is a C int
    assert int(memory.MALLOC_DEFAULTS["MALLOC_MMAP_THRESHOLD_"]) == memory._MALLOPT[0][1]
    assert memory.user_chose({"MALLOC_TOP_PAD_": "1"}) and not memory.user_chose({"PATH": "/bin"})
