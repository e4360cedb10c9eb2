"""Encode and write image files on worker threads while the next frame renders.

OpenCV's encoders release the GIL, so with llvmpipe rendering on one core the PNG/JPEG work
of the previous frame runs on the other. At most ``max_pending`` writes are in flight (memory
stays bounded); the first failure is re-raised by the next :meth:`submit` or by :meth:`close`.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable


class AsyncWriter:
    """A bounded thread pool for file writes; use as a context manager (``close`` waits for all)."""

    def __init__(self, workers: int = 2, max_pending: int = 16):
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="simvo-write")
        self._pending: deque[Future] = deque()
        self._max = max(1, max_pending)

    def submit(self, fn: Callable, *args) -> None:
        while len(self._pending) >= self._max:
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(fn, *args))

    def close(self) -> None:
        try:
            while self._pending:
                self._pending.popleft().result()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "AsyncWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            return
        self.close()
