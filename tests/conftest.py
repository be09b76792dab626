"""Shared pytest fixtures."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from bruce.config import load_robot


@pytest.fixture(scope="session")
def robot():
    """The robot configuration from config/robot.toml."""
    return load_robot()


def run_cli(*args: str, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``bruce <args>`` in a subprocess (the installed console entry point's module)."""
    e = dict(os.environ)
    if env:
        e.update(env)
    return subprocess.run([sys.executable, "-m", "bruce.cli.main", *args], capture_output=True, text=True,
                          timeout=timeout, env=e)


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture(autouse=True)
def _signal_dispositions_restored():
    """Every test leaves SIGINT/SIGTERM as it found them. Commands run in-process (``main([...])``) install their
    own handlers, and a handler left at SIG_IGN is inherited by every later subprocess: Python then never installs
    its KeyboardInterrupt handler there, and a later test's Ctrl-C of ``bruce shm watch`` went unheard."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    yield
    if signal.pthread_sigmask(signal.SIG_BLOCK, set()) != mask:  # a blocked SIGINT is inherited across exec too
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    for sig, handler in saved.items():
        if signal.getsignal(sig) is not handler:
            signal.signal(sig, handler)
