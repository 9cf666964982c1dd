"""Rewrite the committed submissions' scores.json from their predictions, refusing any change of a number.

When the scoring core adds a field to scores.json, the committed entries lack
it and `spbench leaderboard validate` refuses them.  This script re-scores
every frozen-split seed under ``submissions/`` with the options its scores.json
records, checks that every field the file already has is unchanged (the same
tolerance as validation), and only then writes the re-scored document, with
the new fields.  A changed number stops it without writing anything, unless
``--allow-changes`` (after a scoring fix that moves numbers, recorded in
CHANGELOG): then every change is printed and the files are rewritten.

    python tools/rescore_submissions.py [SUBMISSIONS_DIR] [--allow-changes]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from spbench.io import write_json_atomic
from spbench.submission.checks import SCORES_FILE, submission_folders
from spbench.submission.verify import RESCORE_IGNORED, rescore, score_differences
from spbench.tables.predictions import PREDICTIONS_FILE
from spbench.vocabulary import load_vocabulary


def main(root: Path, allow_changes: bool = False) -> int:
    planned, problems = [], []
    for folder in submission_folders(root):
        for seed_dir in sorted(folder.glob("seed*")):
            scores = json.loads((seed_dir / SCORES_FILE).read_text(encoding="utf-8"))
            recomputed = rescore(seed_dir / PREDICTIONS_FILE, scores, load_vocabulary(scores["vocabulary"]["name"]))
            changed = [d for d in score_differences(scores, recomputed, limit=10**6) if "missing (re-scoring" not in d]
            problems += [f"{seed_dir}: {d}" for d in changed]
            kept = {k: scores[k] for k in RESCORE_IGNORED if k in scores and k != "files"}
            planned.append((seed_dir / SCORES_FILE, {**recomputed, **kept}))
    if problems and allow_changes:
        print("\n".join(problems))
        print(f"--allow-changes: {len(problems)} changed fields written")
    elif problems:
        print("\n".join(problems), file=sys.stderr)
        print("refused: re-scoring changes numbers the files hold; nothing written", file=sys.stderr)
        return 1
    for path, document in planned:
        write_json_atomic(path, document)
    print(f"rewrote {len(planned)} scores.json files" + ("" if problems else " (no number changed)"))
    return 0


if __name__ == "__main__":
    argv = [a for a in sys.argv[1:] if a != "--allow-changes"]
    sys.exit(main(Path(argv[0] if argv else "submissions"), allow_changes="--allow-changes" in sys.argv[1:]))
