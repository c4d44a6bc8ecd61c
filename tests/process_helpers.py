"""Helpers of the tests that run transitnet as real processes (test_experiments_hardening.py,
test_hostile_runs.py): waiting with a bound, a child's default SIGINT, its process group."""

from __future__ import annotations

import os
import signal
import time

import pytest


def wait_for(predicate, timeout: float = 120.0, what: str = "", proc=None) -> None:
    """Poll `predicate` until true; fail after `timeout` s, or when `proc` has ended first."""
    t0 = time.monotonic()
    while not predicate():
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate(timeout=30)
            pytest.fail(f"the run ended (exit {proc.returncode}) before {what}:\n{out}\n{err}")
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.02)


def foreground_signals() -> None:
    """Give the child the default SIGINT a program started from a terminal has: when the test
    run itself was started in the background (`cmd &` in a script), SIGINT is inherited as
    ignored and Python would never raise KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for_group_gone(pid: int, timeout: float = 10.0) -> None:
    """No process of the group `pid` leads (an interrupted run's workers) outlives it."""
    def gone() -> bool:
        try:
            os.killpg(pid, 0)
        except ProcessLookupError:
            return True
        return False

    wait_for(gone, timeout=timeout, what="the workers to end")
