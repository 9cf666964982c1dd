"""How far re-scoring the committed submissions moves between OpenBLAS kernels (issue 20).

Re-scores every frozen-split seed under ``submissions/`` in one fresh process per setting (the default
kernel, ``OPENBLAS_CORETYPE=Haswell, SkylakeX, Sandybridge, Zen`` and ``OPENBLAS_NUM_THREADS=1``, the
re-score cache off) and prints, per tolerance kind (:mod:`spbench.scoring.tolerance`), the largest difference of
any number from the default kernel's, and the largest from the committed files.  SkylakeX is skipped on a
CPU without AVX-512.

    python perf/bench_drift.py [SUBMISSIONS_DIR]
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {
    "default": {},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "SkylakeX": {"OPENBLAS_CORETYPE": "SkylakeX"},
    "Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "Zen": {"OPENBLAS_CORETYPE": "Zen"},
    "one-thread": {"OPENBLAS_NUM_THREADS": "1"},
}
DUMP = """
import json, sys
from pathlib import Path
from spbench.io import to_jsonable
from spbench.scoring.tolerance import leaves
from spbench.submission.verify import rescore
from spbench.vocabulary import load_vocabulary
out = {}
for path in sorted(Path(sys.argv[1]).glob("*/seed*/scores.json")):
    scores = json.loads(path.read_text())
    result = rescore(path.parent / "predictions.parquet", scores, load_vocabulary(scores["vocabulary"]["name"]))
    out[str(path.parent)] = dict(leaves(to_jsonable(result)))
json.dump(out, open(sys.argv[2], "w"))
"""


def _numbers(doc: dict) -> dict:
    return {
        (seed, k): v
        for seed, fields in doc.items()
        for k, v in fields.items()
        if isinstance(v, float) and math.isfinite(v)
    }


def _worst(a: dict, b: dict) -> dict[str, tuple[float, str]]:
    from spbench.scoring.tolerance import tolerance_for

    worst: dict[str, tuple[float, str]] = {}
    for key, value in a.items():
        other = b.get(key)
        if not isinstance(other, float) or not math.isfinite(other):
            continue
        kind = tolerance_for(key[1], value).kind
        diff = abs(value - other)
        if diff > worst.get(kind, (-1.0, ""))[0]:
            worst[kind] = (diff, f"{Path(key[0]).parent.name}/{Path(key[0]).name} {key[1]}")
    return worst


def main(root: Path) -> int:
    sys.path.insert(0, str(ROOT))
    from spbench.scoring.tolerance import leaves

    avx512 = "avx512f" in Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else False
    committed = {
        str(p.parent): dict(leaves(json.loads(p.read_text()))) for p in sorted(root.glob("*/seed*/scores.json"))
    }
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, env in SETTINGS.items():
            if name == "SkylakeX" and not avx512:
                print(f"{name}: skipped (no AVX-512 on this CPU)")
                continue
            out = Path(tmp) / f"{name}.json"
            full = {**os.environ, **env, "SPBENCH_RESCORE_CACHE": "0"}
            subprocess.run([sys.executable, "-c", DUMP, str(root), str(out)], env=full, check=True, cwd=ROOT)
            runs[name] = _numbers(json.loads(out.read_text()))
    base = runs["default"]
    print("| setting | exact | reduction | fitted (largest difference from the default kernel) |")
    print("|---|---|---|---|")
    for name, numbers in runs.items():
        worst = _worst(numbers, base)
        cells = [f"{worst.get(k, (0.0, ''))[0]:.2g}" for k in ("exact", "reduction", "fitted")]
        print(f"| {name} | " + " | ".join(cells) + " |")
    worst = _worst(base, _numbers(committed))
    for kind, (diff, where) in sorted(worst.items()):
        print(f"committed files vs default kernel, {kind}: {diff:.2g} at {where}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "submissions"))
