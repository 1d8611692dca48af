"""Thread limits for the runtime's small-matrix work.

The tracker's linear algebra works on 4x4 and 8x8 matrices; a multi-threaded BLAS spends far
more time waking its threads than computing (on a 2-core machine a 6 us triangular solve takes
about 1 ms with two BLAS threads). The runtime runs that work under a limit of one thread.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

_controller: ThreadpoolController | None = None


def _get_controller() -> ThreadpoolController:
    """The process's threadpool controller, built on first use (it inspects loaded libraries)."""
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller


@contextmanager
def limit_blas_threads(n: int = 1) -> Iterator[None]:
    """Run the enclosed block with at most ``n`` BLAS and OpenMP threads, then restore them."""
    with _get_controller().limit(limits=n):
        yield


def set_runtime_threads(n: int = 1) -> None:
    """Limit BLAS and OpenMP threads for the rest of the process (a robot runtime's start-up)."""
    _get_controller().limit(limits=n)
