"""glibc's heap thresholds for a seed stack (sb3_murppo.common.learning.heap)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from sb3_murppo.common.learning import heap
from tests.conftest import ROOT

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# Eight freed blocks of 1 MiB (a stack's activations are of that size), allocated again at once, as a
# stack's minibatches do; the page faults of 30 rounds, before and after keep_freed_memory, in a fresh process
# (the setting lasts for the process). glibc's own malloc and free, so that nothing else the interpreter
# allocates lands on the heap between the blocks.
CHURN = """
import ctypes, json, resource
from sb3_murppo.common.learning import heap

libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]

def faults():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(30):
        blocks = [libc.malloc(1 << 20) for _ in range(8)]
        for block in blocks:
            libc.memset(block, 1, 1 << 20)  # written, as a layer's output is
        for block in blocks:
            libc.free(block)
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

faults()
system = faults()
raised = heap.keep_freed_memory()
faults()
print(json.dumps({"system": system, "raised": raised, "kept": faults(), "again": heap.keep_freed_memory()}))
"""


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's; elsewhere keep_freed_memory returns False")
def test_with_the_thresholds_raised_freed_activations_are_reused_without_page_faults():
    env = {name: value for name, value in os.environ.items() if name not in heap.USER_SETTINGS}
    result = subprocess.run([sys.executable, "-c", CHURN], cwd=ROOT, capture_output=True, text=True, env=env,
                            check=True)
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert figures["raised"] and figures["again"]
    assert figures["system"] > 30 * 1000  # glibc hands the 8 MiB back every round: ~2,000 pages refaulted
    assert figures["kept"] < figures["system"] / 20


def test_the_users_own_heap_settings_stand(monkeypatch):
    assert heap.user_chose_heap_settings({"MALLOC_TRIM_THRESHOLD_": "131072"})
    assert heap.user_chose_heap_settings({"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=131072"})
    assert not heap.user_chose_heap_settings({"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2", "PATH": "/usr/bin"})
    monkeypatch.setattr(heap, "_applied", False)
    monkeypatch.setenv("MALLOC_TOP_PAD_", "0")
    assert heap.keep_freed_memory() is False
