"""Shared pytest fixtures."""

from __future__ import annotations

import os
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
