"""Thread limits for the runtime's small-matrix work.

The tracker's linear algebra works on 4x4 and 8x8 matrices; a multi-threaded BLAS spends far
more time waking its threads than computing (on a 2-core machine a 6 us triangular solve takes
about 1 ms with two BLAS threads). The runtime runs that work under a limit of one thread:
either for the whole process (:func:`set_runtime_threads`, what ``strawpick perceive`` does at
start-up) or around each block (:func:`limit_blas_threads`, which costs about 0.15 ms a call
because threadpoolctl inspects every loaded library, and is skipped once the process-wide
limit is already as low).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

_controller: ThreadpoolController | None = None
_process_limit: int | None = None


def _get_controller() -> ThreadpoolController:
    """The process's threadpool controller, built on first use (it inspects loaded libraries)."""
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller


@contextmanager
def limit_blas_threads(n: int = 1) -> Iterator[None]:
    """Run the enclosed block with at most ``n`` BLAS and OpenMP threads, then restore them."""
    if _process_limit is not None and _process_limit <= n:
        yield
        return
    with _get_controller().limit(limits=n):
        yield


def set_runtime_threads(n: int = 1) -> None:
    """Limit BLAS and OpenMP threads for the rest of the process (a robot runtime's start-up)."""
    global _process_limit
    _get_controller().limit(limits=n)
    _process_limit = n
