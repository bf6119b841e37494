"""Where a study's tasks run: in this process, on a local Dask cluster, or on an existing one.

A task is a module-level function and its arguments (picklable), its result returned in task
order whatever order the tasks finish in, so a study's result does not depend on where it ran.
`scheduler`:
  "local"    a dask.distributed LocalCluster of `workers` processes on 127.0.0.1, one thread each
             (numpy's work is single-threaded here; two threads would share one GIL), no dashboard;
  "none"     one after the other in this process, no Dask;
  an address (tcp://host:8786) of a running scheduler, whose workers have this package installed.
Progress is a bar on stderr, weighted by each task's share of the work (vehicle-steps).
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from link.program.clock import WALL

LOCAL, SERIAL = "local", "none"

Task = tuple[Callable[..., Any], tuple[Any, ...]]


class Progress:
    """[#####.....] done/total units, the current label and the time left, on one line."""

    def __init__(self, total: float, out: Any = None, width: int = 30) -> None:
        self.total, self.done, self.width = total, 0.0, width
        self.out = sys.stderr if out is None else out
        self.start = WALL.now()

    def advance(self, units: float, label: str) -> None:
        self.done += units
        frac = min(1.0, self.done / self.total) if self.total else 1.0
        filled = round(self.width * frac)
        elapsed = WALL.now() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        self.out.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:5.1f} % "
                       f"{label[:40]:40s} eta {eta:4.0f} s")
        if frac >= 1.0:
            self.out.write("\n")
        self.out.flush()


def _client(client: Any, where: Any) -> Any:
    """A Dask client of a cluster or an address; a bad address is one line naming it."""
    try:
        return client(where, timeout=10)
    except (OSError, ValueError, TypeError) as e:
        raise ValueError(f"--scheduler {where}: {e}") from None


def run(tasks: Sequence[Task], weights: Sequence[float], labels: Sequence[str], scheduler: str = LOCAL,
        workers: int = 2) -> list[Any]:
    """Every task's result, in task order."""
    progress = Progress(sum(weights))
    if scheduler == SERIAL:
        results = []
        for (fn, args), w, label in zip(tasks, weights, labels, strict=True):
            results.append(fn(*args))
            progress.advance(w, label)
        return results
    from dask.distributed import Client, LocalCluster, as_completed  # ~1 s to import: only here

    logging.getLogger("distributed").setLevel(logging.WARNING)  # not its INFO lines on our stderr
    cluster = None
    if scheduler == LOCAL:
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
    try:
        with _client(Client, cluster if cluster is not None else scheduler) as client:
            futures = [client.submit(fn, *args, pure=False) for fn, args in tasks]
            index = {f.key: i for i, f in enumerate(futures)}
            results: list[Any] = [None] * len(tasks)
            for fut in as_completed(futures):
                i = index[fut.key]
                results[i] = fut.result()
                progress.advance(weights[i], labels[i])
            return results
    finally:
        if cluster is not None:
            cluster.close()
