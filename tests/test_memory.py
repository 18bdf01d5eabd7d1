"""The allocator setting the command line applies (ssaopost.frames.memory)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ssaopost.frames import memory

_PROBE = r"""
import resource, sys
import numpy as np
from ssaopost.frames.memory import reuse_large_blocks
applied = reuse_large_blocks() if sys.argv[1] == "reuse" else False
a = np.ones(2**24); del a                 # a 128 MB block, touched and freed
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
a = np.ones(2**24)                        # the same size again
print(int(applied), resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _probe(mode):
    out = subprocess.run([sys.executable, "-c", _PROBE, mode], capture_output=True, text=True,
                         check=True).stdout.split()
    return bool(int(out[0])), int(out[1])


def test_a_freed_frame_sized_block_is_reused_without_new_page_faults():
    applied, faults = _probe("reuse")
    if not applied:
        pytest.skip("not Linux with glibc: the setting does not apply")
    _, faults_default = _probe("default")
    assert faults < 16 < faults_default        # (huge pages: >= 64 faults for 128 MB fresh)


def test_other_systems_are_left_alone(monkeypatch):
    monkeypatch.setattr(memory.sys, "platform", "darwin")
    assert memory.reuse_large_blocks() is False
