"""Shared test set-up. The tests live in folders that mirror the package (``physics/``, ``sim/``,
``task/``, ``envs/``, ``algo/``, ``train/``, ...); the shared configs and models they build on stay
here: ``env_scenarios.py`` (small configs every face is tested on), ``reference_model.py`` (an
independent numpy model of the paper's equations) and ``legacy_model.py`` (a frozen copy of the
dense kernels that the exact-work kernels replaced)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:  # the shared modules above, from every sub-folder
    sys.path.insert(0, str(TESTS))


@pytest.fixture
def one_torch_thread():
    """One intra-op thread, as every ``marl-aris`` command sets on the CPU: the per-slot ops and
    networks are small, and a second thread only spins against other processes on a shared
    machine. Use with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
