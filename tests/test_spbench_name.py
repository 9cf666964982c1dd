"""`import spbench`: the distribution's own import name, the same API as `benchmark`, and a clear error when
another distribution's top-level `benchmark` package shadows ours."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import benchmark
import spbench

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, *, path: list[Path], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in path)
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True)


def test_spbench_exports_the_benchmark_api():
    assert spbench.__all__ == benchmark.__all__
    for name in benchmark.__all__:
        assert getattr(spbench, name) is getattr(benchmark, name), name
    assert spbench.__version__ == benchmark.__version__
    assert set(benchmark.__all__) <= set(dir(spbench))


def test_unknown_name_is_an_attribute_error():
    try:
        spbench.score_file  # noqa: B018  (a typo of score_files)
    except AttributeError as e:
        assert "score_file" in str(e)
    else:
        raise AssertionError("a typo'd name resolved")


def test_import_spbench_stays_light(tmp_path):
    code = "import sys, spbench; print(sorted(m for m in ('pandas', 'torch', 'matplotlib') if m in sys.modules))"
    out = _python(code, path=[ROOT], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_foreign_benchmark_package_is_reported(tmp_path):
    """Another distribution's `benchmark` first on the path: `import spbench` says so and how to fix it."""
    (tmp_path / "foreign" / "benchmark").mkdir(parents=True)
    (tmp_path / "foreign" / "benchmark" / "__init__.py").write_text("__version__ = '9.9'\n__all__ = []\n")
    (tmp_path / "ours").mkdir()
    (tmp_path / "ours" / "spbench").symlink_to(ROOT / "spbench", target_is_directory=True)
    out = _python("import spbench", path=[tmp_path / "foreign", tmp_path / "ours"], cwd=tmp_path)
    assert out.returncode != 0
    message = out.stderr.strip().splitlines()[-1]
    assert message.startswith("ImportError: the 'benchmark' package imported from")
    assert str(tmp_path / "foreign" / "benchmark") in message and "pip install --force-reinstall" in message
    # ours first on the path: fine
    ok = _python("import spbench; print(spbench.__version__)", path=[ROOT], cwd=tmp_path)
    assert ok.returncode == 0 and ok.stdout.strip() == benchmark.__version__
