"""Shared pytest fixtures."""

import os

import numpy as np
import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """Point $SPBENCH_CACHE (generated data, image caches) at a temporary folder,
    so tests never read or fill the user's ~/.cache/spbench."""
    old = os.environ.get("SPBENCH_CACHE")
    os.environ["SPBENCH_CACHE"] = str(tmp_path_factory.mktemp("spbench-cache"))
    yield
    if old is None:
        os.environ.pop("SPBENCH_CACHE", None)
    else:
        os.environ["SPBENCH_CACHE"] = old


@pytest.fixture
def rng():
    """A seeded generator: tests are deterministic."""
    return np.random.default_rng(12345)


def pytest_report_header(config):
    """Say on the first lines of every run whether the model process is sandboxed here (issue 21): where it is
    not, the hostile-plugin tests check that runs are marked unsandboxed instead of passing silently."""
    try:
        from spbench.run.sandbox import sandbox_status

        status = sandbox_status()
    except Exception as exc:  # the header must never break collection
        return f"model-process sandbox: unknown ({type(exc).__name__}: {exc})"
    if status.get("kind") == "bubblewrap":
        return f"model-process sandbox: bubblewrap {status.get('version', '')}".rstrip()
    return (
        f"model-process sandbox: NONE on this machine ({status.get('reason', 'no reason given')}); hostile-plugin "
        "tests check that runs are marked unsandboxed"
    )
