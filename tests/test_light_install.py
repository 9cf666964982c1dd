"""`import spbench` and `spbench score` work with the core install alone:
torch, torchvision, timm, pybullet and the other model/data packages are
blocked from import in a subprocess, which then runs the whole scoring demo."""

import json
import subprocess
import sys
import textwrap

BLOCKED = [
    "torch",
    "torchvision",
    "timm",
    "open_clip",
    "ultralytics",
    "transformers",
    "datasets",
    "pybullet",
    "netcal",
    "torchmetrics",
]


def test_scoring_demo_runs_without_model_packages(tmp_path):
    out = tmp_path / "demo"
    code = textwrap.dedent(f"""
        import sys
        BLOCKED = {BLOCKED!r}

        class Blocker:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError(f"blocked in this test: {{name}}")
                return None

        sys.meta_path.insert(0, Blocker())
        from spbench.cli import main
        code = main(["demo", "--out", {str(out)!r}, "--bootstrap", "20"])
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
        print("LOADED", loaded)
        sys.exit(code)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "LOADED []" in proc.stdout
    summary = json.loads((out / "scores" / "scores.json").read_text())
    assert "semantic_projection_accuracy" in summary and "hgn" in summary
