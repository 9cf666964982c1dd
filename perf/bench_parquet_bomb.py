"""A 20 M-row predictions.parquet of about a megabyte, refused from its footer (issue 20).

Run:  python perf/bench_parquet_bomb.py            (20 000 000 rows; --rows to change)

Writes the file into a temporary folder (every sample id "x" from a one-entry dictionary, 13
float32 probability columns of 1/13: constant columns that compress to almost nothing), then
calls ``read_predictions`` on it with ``max_rows=1256`` (the frozen split's rows, what
validation passes) and with the default (``MAX_ROWS``), and reads the honest grasp-yolo seed-0
file for comparison.  Each call runs in its own fresh process, so the peak memory printed
(``ru_maxrss``) is that process's own: the interpreter and imports ("before") plus the call.
Before issue 20 the same file took about 2 minutes and 15 GB before it was refused.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HONEST = ROOT / "submissions" / "grasp-yolo" / "seed0" / "predictions.parquet"
SPLIT_ROWS = 1256


def write_bomb(path: Path, rows: int, *, batch: int = 1 << 20) -> None:
    """``rows`` constant rows, written a batch at a time so that the writer stays small too."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from spbench.vocabulary import load_vocabulary

    grasps = load_vocabulary("v1").ids
    writer = None
    done = 0
    while done < rows:
        n = min(batch, rows - done)
        ids = pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)), pa.array(["x"]))
        probs = pa.array(np.full(n, 1 / len(grasps), dtype=np.float32))
        table = pa.table({"sample_id": ids, **{g: probs for g in grasps}})
        if writer is None:
            writer = pq.ParquetWriter(path, table.schema)
        writer.write_table(table, row_group_size=batch)
        done += n
    assert writer is not None
    writer.close()


def measure(path: str, max_rows: int | None) -> dict[str, object]:
    """One ``read_predictions`` call in this process: wall time, peak RSS, outcome."""
    from spbench.errors import InvalidPredictionsError
    from spbench.tables.predictions import read_predictions
    from spbench.vocabulary import load_vocabulary

    vocab = load_vocabulary("v1")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    start = time.perf_counter()
    try:
        outcome = f"read {len(read_predictions(path, vocab, max_rows=max_rows))} rows"
    except InvalidPredictionsError as err:
        outcome = "refused: " + str(err).splitlines()[0]
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"wall_s": round(wall, 3), "rss_before_mb": round(before), "peak_rss_mb": round(peak), "outcome": outcome}


def in_subprocess(path: Path, max_rows: int | None) -> dict[str, object]:
    command = [sys.executable, __file__, "--measure", str(path)]
    if max_rows is not None:
        command += ["--max-rows", str(max_rows)]
    out = subprocess.run(command, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    result: dict[str, object] = json.loads(out.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=20_000_000)
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    parser.add_argument("--max-rows", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.max_rows)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "predictions.parquet"
        start = time.perf_counter()
        write_bomb(path, args.rows)
        print(f"wrote {args.rows} rows, {path.stat().st_size} bytes, in {time.perf_counter() - start:.1f} s")
        cases = [
            (f"bomb, max_rows={SPLIT_ROWS}", path, SPLIT_ROWS),
            ("bomb, default (MAX_ROWS)", path, None),
            (f"honest grasp-yolo seed0, max_rows={SPLIT_ROWS}", HONEST, SPLIT_ROWS),
        ]
        for label, file, max_rows in cases:
            r = in_subprocess(file, max_rows)
            print(
                f"{label:45s} {r['wall_s']:7.3f} s  peak {r['peak_rss_mb']:5} MB "
                f"(imports {r['rss_before_mb']} MB)  {str(r['outcome'])[:150]}"
            )


if __name__ == "__main__":
    main()
