"""The API from a plain script without a main guard, and from a notebook-like ``__main__`` (issue 23).

A spawned child imports the parent's main module again unless told not to (:mod:`spbench.system.spawn`).
Found by a user: the README's Python example with ``sp.evaluate(...)``, pasted into a ``.py`` file on a
machine where the tiny dataset was not rendered yet, hung for over ten minutes with hundreds of
multiprocessing "freeze_support" errors: every rendering worker ran the script again.  These tests run
such scripts in a fresh interpreter, on a cold cache (``SPBENCH_CACHE`` is a new folder, so GraspSynth
tiny is rendered on its worker pool, and the image cache is built), with a timeout.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from spbench.system.spawn import SpawnProcess, main_module_hidden, spawn_context

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: What the README says ``sp.evaluate`` does, on the tiny size (a cold render takes seconds, not minutes).
EVALUATE_TINY = (
    'run = sp.evaluate("uniform", dataset="graspsynth-v1", split="seed0", size="tiny", out="runs/uniform-tiny")'
)


def readme_python_example() -> str:
    """The first ``python`` block of README.md's "Python API" section that imports spbench."""
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    return next(b for b in blocks if "import spbench" in b)


def _environment(cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SPBENCH_")}
    env.update(
        {
            "SPBENCH_CACHE": str(cache),  # cold: GraspSynth, its image cache and the re-scoring cache start empty
            "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
            "MPLBACKEND": "Agg",
            "TQDM_DISABLE": "1",
        }
    )
    return env


def run_python(args: list[str], cwd: Path, *, timeout: float, stdin: str | None = None) -> tuple[int, str, str]:
    """Run ``python ARGS`` in its own session; on timeout kill the whole group (workers of a hung pool too)."""
    proc = subprocess.Popen(
        [sys.executable, *args],
        cwd=cwd,
        env=_environment(cwd / "cache"),
        stdin=subprocess.PIPE if stdin is not None else subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(stdin, timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(
            f"python {' '.join(args)} did not finish within {timeout:g} s "
            f"({err.count('freeze_support')} 'freeze_support' errors); stderr ends:\n{err[-3000:]}"
        )
    return proc.returncode, out, err


def test_readme_example_without_a_main_guard_finishes_on_a_cold_cache(tmp_path):
    code = readme_python_example()
    assert "__main__" not in code  # the README shows no guard, and needs none
    if "sp.evaluate(" not in code:  # the README names sp.evaluate in its text: run it as a user would
        code += "\n" + EVALUATE_TINY + "\n"
    code += '\nprint("finished", flush=True)\n'
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    status, out, err = run_python([script.name], tmp_path, timeout=240)
    assert "freeze_support" not in err
    assert status == 0, err[-3000:]
    assert out.rstrip().endswith("finished")
    assert (tmp_path / "cache" / "graspsynth-v1" / "tiny-seed0" / "metadata.parquet").is_file()  # rendered here


#: process_map (the re-scoring of submissions, the site's figures) from a main module of each kind.
PROCESS_MAP = textwrap.dedent(
    """
    from spbench.system.parallel import process_map

    print("squares", process_map(pow, [(2, 2), (3, 2), (4, 2)], 2), flush=True)
    """
)


@pytest.mark.parametrize("how", ["script", "module", "stdin"])
def test_process_map_from_an_unguarded_main_module(tmp_path, how):
    """``python plain.py`` and ``python -m plain`` would be re-imported by a plain spawn; stdin (like a
    Jupyter kernel's ``__main__``) never was: all three must print once and exit 0."""
    (tmp_path / "plain.py").write_text(PROCESS_MAP, encoding="utf-8")
    args = {"script": ["plain.py"], "module": ["-m", "plain"], "stdin": ["-"]}[how]
    status, out, err = run_python(args, tmp_path, timeout=120, stdin=PROCESS_MAP if how == "stdin" else None)
    assert "freeze_support" not in err
    assert status == 0, err[-3000:]
    assert out.count("squares") == 1 and "[4, 9, 16]" in out


def test_the_main_module_is_hidden_only_while_a_process_starts():
    main = sys.modules["__main__"]
    before = {k: vars(main).get(k, "<absent>") for k in ("__spec__", "__file__")}
    with main_module_hidden():
        assert main.__spec__ is None and "__file__" not in vars(main)
        with main_module_hidden():  # re-entrant (a pool starting its workers inside a hidden block)
            assert main.__spec__ is None
    assert {k: vars(main).get(k, "<absent>") for k in ("__spec__", "__file__")} == before
    ctx = spawn_context()
    assert ctx.get_start_method() == "spawn" and ctx.Process is SpawnProcess
    process = ctx.Process(target=os.getpid)
    process.start()
    process.join(60)
    assert process.exitcode == 0
    assert {k: vars(main).get(k, "<absent>") for k in ("__spec__", "__file__")} == before
