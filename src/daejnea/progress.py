"""A minimal progress bar for long work (simulation, planning, validation).

Writes to stderr, redraws at most ``max_rate`` times a second, and stays silent
when stderr is not a terminal unless ``enabled=True`` (so logs and tests stay clean).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


class Progress:
    """Progress over ``total`` steps: ``with Progress(total, "simulate") as p: p.update(1)``."""

    def __init__(self, total: int, desc: str = "", *, enabled: bool | None = None, stream=None,
                 width: int = 30, max_rate: float = 10.0):
        self.total = max(int(total), 1)
        self.desc = desc
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", lambda: False)()
        self.enabled = isatty if enabled is None else enabled
        self.width = width
        self.min_interval = 1.0 / max_rate
        self.n = 0
        self.start = time.perf_counter()
        self._last = 0.0

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.perf_counter()
        if self.enabled and (now - self._last >= self.min_interval or self.n >= self.total):
            self._last = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        frac = min(self.n / self.total, 1.0)
        filled = int(round(frac * self.width))
        elapsed = now - self.start
        eta = elapsed * (1.0 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.desc} [{bar}] {100 * frac:5.1f}% {elapsed:6.1f}s (eta {eta:5.1f}s)")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(iterable: Iterable[T], total: int | None = None, desc: str = "", **kwargs) -> Iterator[T]:
    """Iterate over ``iterable`` while drawing a progress bar (see :class:`Progress`)."""
    if total is None:
        total = len(iterable)  # type: ignore[arg-type]
    with Progress(total, desc, **kwargs) as bar:
        for item in iterable:
            yield item
            bar.update(1)
