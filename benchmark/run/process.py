"""The parent's handle on the model process (:class:`ModelProcess`).

Starting it without the parent's argv and with a reduced environment
(:data:`CHILD_ENV_KEEP`, :func:`child_environment`), receiving its messages
within a timeout (:class:`~spbench.errors.PluginTimeoutError`, or
:class:`~spbench.errors.PluginCrashError` when it dies), and killing it with
every process it started (:func:`descendants`).  The child's side is
:mod:`spbench.run.child`.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path

from spbench.errors import PluginCrashError, PluginError, PluginTimeoutError
from spbench.run import wire
from spbench.run.child import _child_main
from spbench.system.memory import MALLOC_DEFAULTS, user_chose
from spbench.system.spawn import spawn_context
from spbench.wording import option

#: Seconds the model may take to import and construct unless told otherwise (``--load-timeout``).
DEFAULT_LOAD_TIMEOUT = 900.0
#: Environment variables the model process keeps (names, or prefixes ending in "_"); every other one
#: of the parent's (tokens, paths of the user's shell, ...) is withheld.
CHILD_ENV_KEEP = (
    "PATH",
    "HOME",
    "USER",
    "LOGNAME",
    "LANG",
    "LANGUAGE",
    "TZ",
    "TERM",
    "TMPDIR",
    "TEMP",
    "TMP",
    "SHELL",
    "PWD",
    "VIRTUAL_ENV",
    "CONDA_PREFIX",
    "LD_LIBRARY_PATH",
    "PYTHONPATH",
    "PYTHONHASHSEED",
    "PYTHONUTF8",
    "PYTHONDONTWRITEBYTECODE",
    "MPLBACKEND",
    "MPLCONFIGDIR",
    "XDG_CACHE_HOME",
    "LC_",
    "OMP_",
    "MKL_",
    "OPENBLAS_",
    "KMP_",
    "CUDA_",
    "NVIDIA_",
    "CUBLAS_",
    "CUDNN_",
    "NCCL_",
    "TORCH_",
    "HF_",
    "TRANSFORMERS_",
    "TIMM_",
    "YOLO_",
    "ULTRALYTICS_",
    "SPBENCH_",
    "MALLOC_",
    "GLIBC_TUNABLES",
    "TQDM_",
    "COVERAGE_",
    "COV_CORE_",
)


#: glibc malloc settings the model process starts with unless the user set their own
#: (:mod:`spbench.system.memory`): the EfficientNet probe's evaluation made 13 million page faults and
#: spent 31 of its 85 CPU seconds in the kernel with glibc's defaults; with large blocks kept,
#: 0.5 million, 2.6 s, 54 -> 27 s wall, byte-identical predictions.  (A 32 MiB mmap threshold,
#: glibc's dynamic ceiling, is not enough: 32 images at 224 px make 50 MB activations.)
CHILD_MALLOC_DEFAULTS = MALLOC_DEFAULTS


def child_environment(environ: dict | None = None) -> dict:
    """The parent's environment less what the model process does not need (:data:`CHILD_ENV_KEEP`),
    plus :data:`CHILD_MALLOC_DEFAULTS` where the parent sets none of the ``MALLOC_`` variables."""
    environ = dict(os.environ if environ is None else environ)
    names = tuple(k for k in CHILD_ENV_KEEP if not k.endswith("_"))
    prefixes = tuple(k for k in CHILD_ENV_KEEP if k.endswith("_"))
    kept = {k: v for k, v in environ.items() if k in names or k.startswith(prefixes)}
    if not user_chose(environ):
        kept.update(CHILD_MALLOC_DEFAULTS)
    return kept


@contextmanager
def _parent_hidden():
    """While the model process is started: the parent's argv and most of its environment are not passed on.

    ``spawn`` hands the child ``sys.argv`` (which names ``--out``, the manifest,
    ...) and ``os.environ``; both are swapped for the duration of ``start()``
    (the child is exec-ed then) and restored at once.
    """
    saved_argv, saved_env = sys.argv, dict(os.environ)
    kept = child_environment(saved_env)
    try:
        sys.argv = ["spbench-model"]
        for key in set(saved_env) - set(kept):
            del os.environ[key]
        os.environ.update({k: v for k, v in kept.items() if k not in saved_env})  # the malloc defaults
        yield {"argv": "withheld", "environment_variables": f"{len(kept)} of {len(saved_env)} passed"}
    finally:
        sys.argv = saved_argv
        for key in set(os.environ) - set(saved_env):
            del os.environ[key]
        for key, value in saved_env.items():
            if os.environ.get(key) != value:
                os.environ[key] = value


def _proc_children() -> dict[int, list[int]]:
    """Linux: parent pid -> child pids of every process (from /proc/PID/stat)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 1 and fields[1].isdigit():
            children.setdefault(int(fields[1]), []).append(int(entry))
    return children


def descendants(pid: int) -> list[int]:
    """Every living descendant of ``pid`` (Linux; empty elsewhere)."""
    if not os.path.isdir("/proc"):
        return []
    tree, found, stack = _proc_children(), [], [pid]
    while stack:
        for child in tree.get(stack.pop(), []):
            found.append(child)
            stack.append(child)
    return found


@dataclass
class ModelProcess:
    """Handle on the child process running a model (see :func:`_child_main`).

    The child is spawned without importing the caller's ``__main__``
    (:func:`spbench.system.spawn.spawn_context`), without the parent's argv and with a reduced
    environment (:func:`_parent_hidden`), isolates itself (:func:`_isolate_child`)
    and, with everything it started, is killed at the end (:meth:`close`).
    """

    spec: str
    model_kwargs: dict
    seed: int = 0
    load_timeout: float | None = DEFAULT_LOAD_TIMEOUT
    network: bool = False
    metadata: dict = field(default_factory=dict)
    environment: dict = field(default_factory=dict)
    trainable: bool = False
    pipe_bytes: int = 1 << 16  # capacity of the results pipe

    def __post_init__(self) -> None:
        # spawned, never forked, and without re-importing the caller's __main__ (a script without a main guard,
        # a notebook): spbench.system.spawn says why and how
        ctx = spawn_context()
        task_recv, self._tasks = ctx.Pipe(duplex=False)
        self._results, result_send = ctx.Pipe(duplex=False)
        self._process = ctx.Process(
            target=_child_main,
            name="spbench-model",
            args=(self.spec, self.model_kwargs, self.seed, task_recv, result_send, self.network),
            daemon=True,
        )
        with _parent_hidden() as hidden:
            self._process.start()
        task_recv.close()
        result_send.close()
        self.pipe_bytes = _widen_pipe(self._results.fileno())
        message = self.receive(self.load_timeout, doing=f"loading model {self.spec!r}", limit="load_timeout")
        if message[0] == "load_error":
            self.close()
            raise PluginError(message[1])
        _, self.metadata, self.environment, self.trainable = message
        self.environment.setdefault("isolation", {}).update(hidden)

    def send(self, *task) -> None:
        try:
            self._tasks.send(task)
        except (BrokenPipeError, OSError):
            pass  # the child died; receive() reports how

    def poll(self, wait: float | None) -> bool:
        """Whether a message (or the end of a dead child's pipe) can be read within ``wait`` seconds."""
        try:
            return self._results.poll(wait)
        except OSError:
            return True  # receive() reports the death

    def timed_out(self, timeout: float | None, *, doing: str, limit: str = "timeout") -> PluginTimeoutError:
        """Stop the child and describe why: it did not answer within ``timeout`` seconds (the option
        that sets it: ``limit``, a :data:`spbench.wording.OPTIONS` name)."""
        self.kill()
        return PluginTimeoutError(
            f"model {self.spec!r} did not finish {doing} within {timeout:g} s; "
            f"it was stopped (raise {option(limit)} if it is just slow)"
        )

    def receive(self, timeout: float | None, *, doing: str, limit: str = "timeout"):
        """The next message from the child; PluginTimeoutError / PluginCrashError otherwise."""
        if not self.poll(timeout):
            raise self.timed_out(timeout, doing=doing, limit=limit)
        try:
            # a frame of JSON and numpy arrays (spbench.run.wire), never unpickled: the model process runs plugin code
            return wire.decode(self._results.recv_bytes(wire.MAX_MESSAGE_BYTES))
        except wire.MalformedMessage:
            self.kill()
            raise
        except (EOFError, OSError) as exc:
            if isinstance(exc, OSError) and "bad message length" in str(exc):  # recv_bytes: a frame over its limit
                self.kill()
                raise wire.MalformedMessage(
                    f"the model process of {self.spec!r} sent a message of more than {wire.MAX_MESSAGE_BYTES} "
                    f"bytes while {doing}; it was stopped (its outputs are too large: features of at most 8 192 "
                    "values per sample)"
                ) from None
            self._process.join(5)
            code = self._process.exitcode
            how = f"exit code {code}" if code is None or code >= 0 else f"signal {-code}"
            raise PluginCrashError(
                f"the model process of {self.spec!r} died ({how}) while {doing} "
                "(out of memory? a crash in native code?)"
            ) from None

    def kill_descendants(self) -> int:
        """SIGKILL every process the model started (they are all its descendants: it is a subreaper)."""
        pid, killed = self._process.pid, 0
        if pid is None:
            return 0
        for _ in range(10):  # a process may fork while its siblings are killed: repeat until none is left
            found = descendants(pid)
            if not found:
                break
            for child in found:
                with suppress(OSError):
                    os.kill(child, signal.SIGKILL)
                    killed += 1
            time.sleep(0.01)
        with suppress(OSError):  # and whatever else is in its process group
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
        return killed

    def kill(self) -> None:
        if self._process.is_alive():
            self.kill_descendants()
            self._process.kill()
        self._process.join(5)

    def close(self) -> None:
        """Kill what the model started, ask the child to stop; kill it if it does not within a few seconds."""
        if self._process.is_alive():
            self.kill_descendants()
        self.send("stop")
        self._process.join(5)
        self.kill()
        self._tasks.close()
        self._results.close()


def _widen_pipe(fd: int) -> int:
    """Ask Linux for a 1 MiB pipe buffer (the default 64 KiB holds ~9 batch outputs); its size in bytes."""
    try:
        import fcntl  # lazy: POSIX only (Linux pipe sizes)

        set_size, get_size = getattr(fcntl, "F_SETPIPE_SZ", 1031), getattr(fcntl, "F_GETPIPE_SZ", 1032)
        try:
            fcntl.fcntl(fd, set_size, 1 << 20)
        except OSError:  # above /proc/sys/fs/pipe-max-size: keep the default
            pass
        return int(fcntl.fcntl(fd, get_size))
    except (ImportError, OSError):
        return 1 << 16
