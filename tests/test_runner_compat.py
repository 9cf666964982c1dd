"""``benchmark.runner`` after issue 12: a re-export of :mod:`benchmark.run` and the names that moved out."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import benchmark.errors
import benchmark.image_cache
import benchmark.registry
import benchmark.run

REPO = Path(__file__).resolve().parents[1]

#: Every public name benchmark/runner.py defined before the split.
OLD_PUBLIC = """
CHILD_ENV_KEEP CHUNK_DIR CHUNK_PLAN_KEY COALESCE_SECONDS DECODE_THREADS DEFAULT_FIT_TIMEOUT
DEFAULT_LOAD_TIMEOUT FLUSH_BATCHES FLUSH_SECONDS INPUTS_DIR LOCK_FILE PLAN_VERSION PREDICTIONS_FILE
PREFETCH RUN_FILES SAMPLE_COLUMNS SPLIT_ORDER ChunkWriter ForeignChunkError ModelProcess OpaqueInputs
PluginCrashError PluginTimeoutError RunResult check_spec child_environment chunk_bounds chunk_files
descendants environment_info evaluate finished_chunks fit_data focus_of git_commit ids_hash load_depths
load_images lock_output merge_shards model_ids parse_shard plan_fingerprint read_chunks samples_problems
shard_bounds to_real_ids train_yolo_labels validate_block work_order write_chunk
""".split()


def test_the_shim_re_exports_every_old_public_name_from_its_new_home():
    import benchmark.runner as runner

    assert sorted(runner.__all__) == sorted(OLD_PUBLIC)
    homes = (benchmark.run, benchmark.image_cache, benchmark.registry, benchmark.errors)
    for name in OLD_PUBLIC:
        value = getattr(runner, name)
        assert any(getattr(home, name, None) is value for home in homes), name
    assert runner.load_images is benchmark.image_cache.load_images
    assert runner.check_spec is benchmark.registry.check_spec
    assert runner.PluginTimeoutError is benchmark.errors.PluginTimeoutError


def test_benchmark_run_exports_what_it_lists():
    assert len(set(benchmark.run.__all__)) == len(benchmark.run.__all__)
    for name in benchmark.run.__all__:
        assert hasattr(benchmark.run, name), name


def test_the_plugin_interface_imports_neither_the_run_package_nor_the_runner():
    code = (
        "import sys, benchmark.plugin, benchmark.registry; "
        "print(sorted(m for m in sys.modules if m.startswith(('benchmark.run', 'benchmark.runner'))))"
    )
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert found.stdout.strip() == "[]"


def test_nothing_in_the_repository_imports_the_shim():
    pattern = re.compile(r"benchmark\.runner\b|from benchmark import runner")
    # test_layers names the shim in its tier table (as text; it imports nothing)
    allowed = {REPO / "benchmark" / "runner.py", Path(__file__).resolve(), REPO / "tests" / "test_layers.py"}
    users = [
        str(path.relative_to(REPO))
        for folder in ("benchmark", "baselines", "leaderboard", "tests", "perf", "tools")
        for path in (REPO / folder).rglob("*.py")
        if path not in allowed and pattern.search(path.read_text(encoding="utf-8"))
    ]
    assert users == []
