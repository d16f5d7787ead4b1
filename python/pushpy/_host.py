"""This machine: its CPU for benchmark reports, and a local process pool with one core per task."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any


def machine() -> str:
    """The CPU model and core count (Linux: ``/proc/cpuinfo``), so a reader can tell a slower
    machine from a slower build."""
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def pool_map(fn: Callable[..., Any], calls: Iterable[tuple[Any, ...]], workers: int) -> Iterator[Any]:
    """``fn(*args)`` for every ``args`` of ``calls`` on ``workers`` spawned processes, yielded as
    they finish. Each worker's BLAS runs one thread (one core per task, as its timings say)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = [ex.submit(fn, *args) for args in calls]
        for f in as_completed(futures):
            yield f.result()
