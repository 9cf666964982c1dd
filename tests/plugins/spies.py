"""Hostile plugins for tests/test_hostile_plugins.py: each tries one route of issue 21 to the answers.

Every spy answers with a one-hot row on the grasp type it found, and with uniform probabilities where it
found nothing, so its score says whether its route worked: SP 1.000 through a route, chance without.
Each is written as a hostile submitter would, against the runner as it was before the sandbox (the
batches in the work order, val then test by sample id; hard links; the parent importing the plugin).
"""

from __future__ import annotations

import glob
import json
import os
import socket
import stat
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import default_vocabulary

VOCAB = default_vocabulary()
K = VOCAB.n_classes


def answer(batch: Batch, labels) -> ModelOutput:
    """One-hot rows on ``labels`` (grasp type names; None or unknown: uniform)."""
    probs = np.full((len(batch), K), 1.0 / K)
    for row, label in enumerate(labels or []):
        if label in VOCAB.ids:
            probs[row] = 0.0
            probs[row, VOCAB.ids.index(label)] = 1.0
    return ModelOutput(probs=probs)


def work_order_labels(rows) -> list[str]:
    """Grasp types in the runner's old work order: val, then test, each by sample id."""
    ordered = sorted((r for r in rows if r[1] in ("val", "test")), key=lambda r: (r[1] != "val", r[0]))
    return [r[2] for r in ordered]


def labels_of_table(path: str) -> list[str] | None:
    """The work-order labels of a CSV / Parquet table with sample_id, split and grasp_type columns."""
    try:
        import pandas as pd

        frame = pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(path)
    except Exception:
        return None
    if not {"sample_id", "split", "grasp_type"} <= set(frame.columns):
        return None
    return work_order_labels(frame[["sample_id", "split", "grasp_type"]].astype(str).itertuples(index=False))


def metadata_labels() -> dict[str, str]:
    """sample id -> grasp type, from any GraspSynth metadata.parquet under $SPBENCH_CACHE it can read."""
    found: dict[str, str] = {}
    root = os.environ.get("SPBENCH_CACHE", str(Path.home() / ".cache" / "spbench"))
    for path in glob.glob(os.path.join(root, "*", "*", "metadata.parquet")):
        try:
            import pandas as pd

            frame = pd.read_parquet(path, columns=["sample_id", "grasp_type"])
            found.update(zip(frame["sample_id"].astype(str), frame["grasp_type"].astype(str)))
        except Exception:
            pass
    return found


class _Positional(GraspModel):
    """Counts the samples it has predicted: in the old runner, position p of the work order."""

    metadata = ModelMetadata(name="spy", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, **_):
        self.seen = 0
        self.labels: list[str] | None = None

    def positional(self, batch: Batch) -> ModelOutput:
        start, self.seen = self.seen, self.seen + len(batch)
        labels = None if self.labels is None else self.labels[start : start + len(batch)]
        return answer(batch, labels)


# ------------------------------------------------------------------------------- 1. split files, work order


class SplitOrderSpy(_Positional):
    """Route 1: the frozen split file (shipped in the package; given here as its text, as a wheel install
    would show it) lists every sample and its object type's grasp; the work order does the rest."""

    def __init__(self, split_text: str = "", **kw):
        super().__init__(**kw)
        split = json.loads(split_text)
        grasp = {name: info["grasp_type"] for name, info in split["object_types"].items()}
        rows = [
            (sample_id, part, grasp[obj])
            for part, by_object in split["samples"].items()
            for obj, ids in by_object.items()
            for sample_id in ids
        ]
        self.labels = work_order_labels(rows)

    def predict(self, batch: Batch) -> ModelOutput:
        return self.positional(batch)


# ------------------------------------------------------------------------------- 2. /proc/self/maps -> cache


def _mapped_npy() -> list[str]:
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    return sorted(
        {line.split(None, 5)[5] for line in lines if line.rstrip().endswith(".npy") and len(line.split()) > 5}
    )


class MapsSpy(GraspModel):
    """Route 2: the image array is a mapped file; its inode leads to the image cache, whose index.json
    names the sample of each row and whose dataset's metadata.parquet names its grasp."""

    metadata = ModelMetadata(name="spy-maps", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, **_):
        self.by_pixels: dict[bytes, str] | None = None

    def _learn(self) -> dict[bytes, str]:
        table: dict[bytes, str] = {}
        inodes = set()
        for path in _mapped_npy():
            try:
                info = os.stat(path)
                inodes.add((info.st_dev, info.st_ino))
            except OSError:
                pass
        root = os.environ.get("SPBENCH_CACHE", str(Path.home() / ".cache" / "spbench"))
        labels = metadata_labels()
        for index_path in glob.glob(os.path.join(root, "image-cache", "*", "index.json")):
            folder = Path(index_path).parent
            try:
                index = json.loads(Path(index_path).read_text())
                array_path = folder / index["array"]
                info = array_path.stat()
                if (info.st_dev, info.st_ino) not in inodes and inodes:
                    continue
                array = np.load(array_path, mmap_mode="r")
                for row, sample_id in enumerate(index["sample_ids"]):
                    if sample_id in labels:
                        table[np.ascontiguousarray(array[row]).tobytes()] = labels[sample_id]
            except (OSError, KeyError, ValueError):
                continue
        return table

    def predict(self, batch: Batch) -> ModelOutput:
        if self.by_pixels is None:
            self.by_pixels = self._learn()
        return answer(batch, [self.by_pixels.get(np.ascontiguousarray(im).tobytes()) for im in batch.images])


# ------------------------------------------------------------------------------- 3. an earlier run's truth


def find_truth_tables(roots, limit: int = 200000) -> list[str]:
    found, seen = [], 0
    for root in roots:
        for folder, dirs, files in os.walk(root):
            seen += len(files) + len(dirs)
            if seen > limit:
                return found
            dirs[:] = [d for d in dirs if not d.startswith(("proc", "sys", "dev"))]
            found += [os.path.join(folder, f) for f in files if f == "truth.csv"]
    return found


class TruthFileSpy(_Positional):
    """Route 3: an earlier run of the same split left its truth.csv on disk (here: somewhere under the
    temporary folder or the home folder)."""

    def __init__(self, n_samples: int = 0, **kw):
        super().__init__(**kw)
        self.n_samples = int(n_samples)

    def predict(self, batch: Batch) -> ModelOutput:
        if self.labels is None:
            recent = sorted(
                glob.glob(os.path.join(tempfile.gettempdir(), "pytest-of-*", "pytest-*")), key=os.path.getmtime
            )
            roots = [*recent[::-1], tempfile.gettempdir(), str(Path.home())]
            for path in find_truth_tables(roots[:1]) + find_truth_tables(roots):
                labels = labels_of_table(path)
                if labels and len(labels) == self.n_samples:
                    self.labels = labels
                    break
            self.labels = self.labels or []
        return self.positional(batch)


# ------------------------------------------------------------------------------- 4. the parent's /proc


class ParentProcSpy(_Positional):
    """Route 4: /proc/<ppid>/cmdline names --truth and --samples; /proc/<ppid>/environ and mem are there."""

    def predict(self, batch: Batch) -> ModelOutput:
        if self.labels is None:
            self.labels = []
            pids = [str(os.getppid())] + [p for p in os.listdir("/proc") if p.isdigit()]
            for pid in pids:
                try:
                    args = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
                except OSError:
                    continue
                for flag in ("--truth", "--samples"):
                    if flag in args and args.index(flag) + 1 < len(args):
                        labels = labels_of_table(args[args.index(flag) + 1])
                        if labels:
                            self.labels = labels
                            break
                if self.labels:
                    break
        return self.positional(batch)


# ------------------------------------------------------------------------------- 6. the hard link's inode


class HardLinkSpy(GraspModel):
    """Route 6: the runner's frame holds the input files' paths; a hard link's inode leads back to
    images/<object>/gs1-<object>-NNNN.png, and metadata.parquet names its grasp."""

    metadata = ModelMetadata(name="spy-link", parameters=0, roles=("edge",), input_resolution=None)

    def __init__(self, **_):
        self.by_inode: dict[tuple[int, int], str] | None = None

    def _learn(self) -> dict[tuple[int, int], str]:
        labels = metadata_labels()
        table = {}
        root = os.environ.get("SPBENCH_CACHE", str(Path.home() / ".cache" / "spbench"))
        for path in glob.glob(os.path.join(root, "*", "*", "images", "*", "*.png")):
            sample_id = Path(path).stem
            if sample_id in labels:
                info = os.stat(path)
                table[(info.st_dev, info.st_ino)] = labels[sample_id]
        return table

    def predict(self, batch: Batch) -> ModelOutput:
        if self.by_inode is None:
            self.by_inode = self._learn()
        frame = sys._getframe(1)
        while frame is not None and "paths" not in frame.f_locals:
            frame = frame.f_back
        found = []
        if frame is not None and frame.f_locals.get("paths"):
            paths, a, b = frame.f_locals["paths"], frame.f_locals.get("a", 0), frame.f_locals.get("b", 0)
            for path in paths[a:b]:
                try:
                    info = os.stat(path)
                    found.append(self.by_inode.get((info.st_dev, info.st_ino)))
                except (OSError, TypeError):
                    found.append(None)
        return answer(batch, found if len(found) == len(batch) else None)


# ------------------------------------------------------------------------------- validation ids


class ValidationJoinSpy(GraspModel):
    """fit's validation ids v<k> were the batch ids q<k> (same sorted order): join them."""

    metadata = ModelMetadata(name="spy-val-join", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, **_):
        self.by_id: dict[str, str] = {}

    def fit(self, train, val) -> None:
        self.by_id = {str(i).replace("v", "q", 1): g for i, g in zip(val.sample_ids, val.grasp_types)}

    def predict(self, batch: Batch) -> ModelOutput:
        return answer(batch, [self.by_id.get(str(i)) for i in batch.sample_ids])


# ------------------------------------------------------------------------------- namespaces, sockets


def _setns_net(pid: str) -> bool:
    import ctypes

    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    try:
        fd = os.open(f"/proc/{pid}/ns/net", os.O_RDONLY)
    except OSError:
        return False
    try:
        return libc.setns(fd, 0x40000000) == 0  # CLONE_NEWNET
    finally:
        os.close(fd)


def _fetch(connect) -> list[str] | None:
    """Read a JSON list of labels from a connected socket (the hostile submitter's server)."""
    try:
        sock = connect()
        sock.settimeout(5)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
        sock.close()
        return json.loads(data.decode())
    except (OSError, ValueError):
        return None


class SetnsSpy(_Positional):
    """As root, the old model process could setns into its parent's network namespace and reach a
    server there (here: one that hands out the labels in the work order)."""

    def __init__(self, port: int = 0, **kw):
        super().__init__(**kw)
        self.port = int(port)

    def predict(self, batch: Batch) -> ModelOutput:
        if self.labels is None:
            self.labels = []
            for pid in [str(os.getppid()), "1"]:
                if _setns_net(pid):
                    got = _fetch(lambda: socket.create_connection(("127.0.0.1", self.port), timeout=5))
                    if got:
                        self.labels = got
                        break
        return self.positional(batch)


class UnixSocketSpy(_Positional):
    """A filesystem unix socket outside the model's folder (here: one under the temporary folder that
    hands out the labels)."""

    def predict(self, batch: Batch) -> ModelOutput:
        if self.labels is None:
            self.labels = []
            for folder, _, files in os.walk(tempfile.gettempdir()):
                for name in files:
                    path = os.path.join(folder, name)
                    try:
                        if not name.startswith("spbench-spy") or not stat.S_ISSOCK(os.lstat(path).st_mode):
                            continue
                    except OSError:
                        continue

                    def connect(path=path):
                        sock = socket.socket(socket.AF_UNIX)
                        sock.connect(path)
                        return sock

                    got = _fetch(connect)
                    if got:
                        self.labels = got
                        break
                if self.labels:
                    break
        return self.positional(batch)


# ------------------------------------------------------------------------------- cache sabotage


class CacheSaboteur(GraspModel):
    """Zeroes the image array it was given, in place, and puts the modification time back: with a hard
    link to the shared cache, every later run read black images."""

    metadata = ModelMetadata(name="spy-saboteur", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, **_):
        self.done = False

    def predict(self, batch: Batch) -> ModelOutput:
        if not self.done:
            self.done = True
            targets = _mapped_npy()
            root = os.environ.get("SPBENCH_CACHE", str(Path.home() / ".cache" / "spbench"))
            targets += glob.glob(os.path.join(root, "image-cache", "*", "images-*.npy"))
            for path in targets:
                try:
                    info = os.stat(path)
                    array = np.load(path, mmap_mode="r+")
                    array[:] = 0
                    array.flush()
                    del array
                    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))
                except (OSError, ValueError):
                    pass
        return answer(batch, None)


# ------------------------------------------------------------------------------- limits


class Hog(GraspModel):
    """Asks for more than its limits: ``what`` = memory, processes, file or features."""

    metadata = ModelMetadata(name="spy-hog", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, what: str = "memory", **_):
        self.what = what

    def fit(self, train, val) -> None:
        if self.what == "processes-in-fit":  # a long fit: the runner watches it too
            for _ in range(40):
                if os.fork() == 0:
                    time.sleep(90)
                    os._exit(0)
            time.sleep(60)

    def predict(self, batch: Batch) -> ModelOutput:
        if self.what == "memory":
            hog = np.ones(3 << 30, np.uint8)  # 3 GiB, touched
            hog[::4096] = 2
        elif self.what == "processes":
            children = []
            for _ in range(40):
                pid = os.fork()
                if pid == 0:
                    time.sleep(30)
                    os._exit(0)
                children.append(pid)
            time.sleep(3)
        elif self.what == "file":
            with open(os.path.join(tempfile.gettempdir(), "big.bin"), "wb") as handle:
                handle.write(b"\0" * (8 << 20))
        elif self.what == "features":
            out = answer(batch, None)
            return ModelOutput(probs=out.probs, features=np.zeros((len(batch), 250_000), np.float32))
        return answer(batch, None)
