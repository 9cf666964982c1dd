"""One import name: installing spbench adds ``spbench`` and nothing else, and distributions that use the
generic names of the repository's folders (``benchmark``, ``baselines``, ``leaderboard``) change nothing."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import spbench

ROOT = Path(__file__).resolve().parents[1]
GENERIC = ("benchmark", "baselines", "leaderboard")


@pytest.fixture(scope="module")
def stand_ins(tmp_path_factory) -> Path:
    """Three small distributions named like the repository's folders, each of which breaks on import."""
    site = tmp_path_factory.mktemp("stand-ins")
    for name in GENERIC:
        (site / name).mkdir()
        (site / name / "__init__.py").write_text(f"raise ImportError('the stand-in {name} was imported')\n")
        dist = site / f"{name}-9.9.dist-info"
        dist.mkdir()
        (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 9.9\n")
        (dist / "top_level.txt").write_text(f"{name}\n")
    return site


def _python(args: list[str], stand_ins: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SPBENCH_QUIET")}
    env["PYTHONPATH"] = str(stand_ins)
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_stand_ins_are_what_a_plain_import_finds(stand_ins, tmp_path):
    out = _python(["-c", "import benchmark"], stand_ins, tmp_path)
    assert out.returncode != 0 and "the stand-in benchmark was imported" in out.stderr


def test_commands_and_the_api_work_beside_the_stand_ins(stand_ins, tmp_path):
    for args in (["-m", "spbench", "--help"], ["-m", "spbench", "models", "list"], ["-m", "spbench", "demo", "--help"]):
        out = _python(args, stand_ins, tmp_path)
        assert out.returncode == 0, (args, out.stderr[-2000:])
    code = (
        "import sys, pkgutil, importlib, spbench as sp\n"
        "assert callable(sp.build_leaderboard) and callable(sp.score_files)\n"
        "for m in pkgutil.walk_packages(sp.__path__, 'spbench.'):\n"
        "    if not m.name.startswith(('spbench.baselines.llava', 'spbench.__main__')):\n"
        "        importlib.import_module(m.name)\n"
        "import spbench.baselines, spbench.leaderboard.build\n"
        "print(sorted(n for n in sys.modules if n.split('.')[0] in ('benchmark', 'baselines', 'leaderboard')))\n"
    )
    out = _python(["-c", code], stand_ins, tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_a_demo_scores_beside_the_stand_ins(stand_ins, tmp_path):
    out = _python(["-m", "spbench", "demo", "--out", str(tmp_path / "demo")], stand_ins, tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "demo" / "scores" / "scores.json").is_file()


def test_old_plugin_specs_resolve_with_a_notice(capsys):
    from spbench.run.registry import _NOTICED, load_object

    _NOTICED.clear()
    cls = load_object("baselines.uniform:UniformModel")
    assert cls.__module__ == "spbench.baselines.uniform"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "spbench.baselines.uniform:UniformModel" in err and "removed in 1.0" in err
    load_object("baselines.uniform:UniformModel")
    assert capsys.readouterr().err == ""  # once per spec


def test_the_wheel_installs_one_import_name(tmp_path):
    pytest.importorskip("hatchling", reason="building the wheel needs hatchling (the dev extra installs it)")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            str(ROOT),
            "-w",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("spbench-*.whl")
    tops = {n.split("/")[0] for n in zipfile.ZipFile(wheel).namelist()}
    assert tops == {"spbench", f"spbench-{spbench.__version__}.dist-info"}, tops
