"""Run independent training calls in worker processes (reproduce's seeds, crossval's folds)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any, TypeVar

from moveint.errors import ConfigError, warn

R = TypeVar("R")


def run_calls(fn: Callable[..., R], calls: Sequence[tuple[Any, ...]], jobs: int = 1,
              done: Callable[[R], None] | None = None, progress: bool = True) -> list[R]:
    """``[fn(*c, progress=...) for c in calls]``, ``jobs`` at a time; results in call order.

    ``fn`` must be a module-level function (workers import it). With one job (or one call) it
    runs here with ``progress`` as given; in worker processes with ``progress=False`` so bars do not
    interleave. ``done`` is called with each result as it finishes.
    """
    if jobs <= 1 or len(calls) <= 1:
        out = []
        for c in calls:
            out.append(fn(*c, progress=progress))
            if done is not None:
                done(out[-1])
        return out
    results: list[Any] = [None] * len(calls)
    # spawn: a fresh interpreter per worker (torch and fork do not mix)
    try:
        with ProcessPoolExecutor(min(jobs, len(calls)), mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_with_warnings, fn, *c): i for i, c in enumerate(calls)}
            for fut in as_completed(futures):
                results[futures[fut]], said = fut.result()
                for message, category in said:  # as the serial path would: at the user's call
                    warn(message, category)
                if done is not None:
                    done(results[futures[fut]])
    except BrokenProcessPool as exc:
        raise ConfigError(f"a worker process stopped abruptly ({exc}). {_UNGUARDED} Or the "
                          "machine ran out of memory: use fewer jobs. Runs that finished are "
                          "on disk and are re-used when you start again.") from None
    return results


def _with_warnings(fn: Callable[..., R], *args: Any) -> tuple[R, list[tuple[str, type[Warning]]]]:
    """Run ``fn`` in a worker and hand its warnings to the parent, which says them where the
    user sees them (a worker's own would name a line of concurrent.futures, in another format)."""
    with warnings.catch_warnings(record=True) as said:
        out = fn(*args, progress=False)
    return out, [(str(w.message), w.category) for w in said]


_UNGUARDED = ("Worker processes (jobs > 1) start a fresh Python that imports your script: "
              "a script must call moveint under `if __name__ == \"__main__\":`, or use jobs=1.")
