"""Child processes that never run the caller's main module again: :func:`spawn_context`.

spbench starts processes in a few places: the rendering pools of GraspSynth and of the attribute corpus
(:mod:`spbench.data.graspsynth`, :mod:`spbench.data.attributes`) and
:func:`spbench.system.parallel.process_map` (re-scoring submissions, drawing a site's figures). All of
them *spawn* a fresh interpreter: a fork could deadlock on the BLAS, torch or tqdm threads the parent
may hold.

**The trap.**  Before it runs its target, a spawned child imports the parent's main module again (as
``__mp_main__``), so that functions defined there can be unpickled: the parent records
``__main__.__spec__.name``, or else ``__main__.__file__``, when it starts the child
(``multiprocessing.spawn.get_preparation_data``) and the child's ``prepare()`` imports it.  A plain
script without an ``if __name__ == "__main__":`` guard is therefore run once more in every child.  The
README's ``sp.evaluate(...)`` in such a script, on a machine where the tiny dataset was not rendered
yet, re-ran the whole script in each rendering worker; each tried to start its own pool during its
bootstrapping phase and died with multiprocessing's "freeze_support" error; the pool replaced every
dead worker, for ever (issue 23).  The multiprocessing documentation asks for the main guard
("Safe importing of main module"); a library called from scripts and notebooks cannot rely on it.

**What this module does.** No child of spbench needs the caller's main module: every target is a
function of an importable module (``spbench.data.graspsynth._chunk_job``, the tasks given to
``process_map``, which must be module-level functions of an importable module for that reason).
:class:`SpawnProcess` therefore hides ``__main__.__spec__`` and ``__main__.__file__`` while it is
started (:func:`main_module_hidden`; under a lock, restored as soon as ``start()`` returns, exceptions
included). The child is then told of no main module at all: the case multiprocessing handles for the
interactive interpreter, ``python -c``, a script on stdin and Jupyter kernels, whose ``__main__`` has
neither attribute. The pools get it through their documented ``context`` / ``mp_context`` arguments:
:func:`spawn_context` is the ``spawn`` context with this Process class, so every worker a ``Pool`` or
``ProcessPoolExecutor`` starts, replacements included, is started this way.

Not chosen: the ``forkserver`` method (its children run the same ``prepare()`` and import the main
module too; its server is process-wide state shared with the caller's own pools);
``multiprocessing.freeze_support()`` (it only concerns frozen Windows executables);
``subprocess`` running ``python -m ...`` for the pools (``Pool`` and ``ProcessPoolExecutor`` need a
multiprocessing context).  The runner's model process is not started here: it runs plugin code, so it
is ``python -m spbench.run`` started with :mod:`subprocess` (inside a sandbox, with JSON-and-array
frames on its pipes and no pickle either way; :mod:`spbench.run.process`), and it imports no main
module either.  ``tests/test_script_safety.py`` runs the README's example from a script without a main guard
on a cold cache, so a change of this behaviour in a future Python is seen at once.
"""

from __future__ import annotations

import multiprocessing.context
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["SpawnContext", "SpawnProcess", "main_module_hidden", "spawn_context"]

#: Held while ``__main__`` is hidden: two threads starting processes at once (a pool's worker
#: handler thread replacing a worker, say) must not restore each other's attributes half way.
_LOCK = threading.RLock()
#: The attributes of ``__main__`` that make a spawned child import it (read by
#: ``multiprocessing.spawn.get_preparation_data`` when ``start()`` is called).
_MAIN_ATTRIBUTES = ("__spec__", "__file__")
_MISSING = object()


@contextmanager
def main_module_hidden() -> Iterator[None]:
    """While inside: ``__main__`` has ``__spec__ = None`` and no ``__file__``, so a process spawned now
    imports no main module; both are restored on the way out (their absence too)."""
    with _LOCK:
        main = sys.modules.get("__main__")
        if main is None:
            yield
            return
        namespace = vars(main)
        saved = {name: namespace.get(name, _MISSING) for name in _MAIN_ATTRIBUTES}
        try:
            namespace["__spec__"] = None  # get_preparation_data reads __spec__ unconditionally: None, not absent
            namespace.pop("__file__", None)
            yield
        finally:
            for name, value in saved.items():
                if value is _MISSING:
                    namespace.pop(name, None)
                else:
                    namespace[name] = value


class SpawnProcess(multiprocessing.context.SpawnProcess):
    """A ``spawn`` process whose child does not import the parent's ``__main__`` (see the module)."""

    def start(self) -> None:
        with main_module_hidden():
            super().start()


class SpawnContext(multiprocessing.context.SpawnContext):
    """The ``spawn`` context whose processes, pool workers included, are :class:`SpawnProcess`."""

    Process = SpawnProcess


_CONTEXT = SpawnContext()


def spawn_context() -> SpawnContext:
    """The multiprocessing context spbench starts every child process with (``Pool``, ``Pipe``,
    ``Process``, or ``mp_context=`` of a ``ProcessPoolExecutor``)."""
    return _CONTEXT
