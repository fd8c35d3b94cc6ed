"""Progress of long loops (build-gt's pairs, eval's samples): elapsed time and an ETA on every line.

On a terminal a tqdm bar sits under the lines (stderr, gone when the loop ends); when stderr is not
a terminal (a log file, CI) only the lines are written, one per item, so logs stay readable.
tqdm does the timing arithmetic and the formatting (``format_interval``).
"""

from __future__ import annotations

import sys
import time
from typing import Callable

Say = Callable[[str], None]  # how a stage reports progress: one line at a time (stderr at the CLI)


class Steps:
    """``steps = Steps(total, "pairs", say)``; ``steps.done(message)`` after each item; ``steps.close()``.

    Each message is said with " (ELAPSED, about ETA left)" appended."""

    def __init__(self, total: int, unit: str, say: Say, bar: bool | None = None):
        self.total, self.say, self.n = total, say, 0
        self.t0 = time.perf_counter()
        from tqdm import tqdm  # only where a loop reports: `Say` is imported everywhere

        show = sys.stderr.isatty() if bar is None else bar
        self.bar = tqdm(total=total, unit=unit, file=sys.stderr, leave=False, disable=not show, dynamic_ncols=True)

    def done(self, message: str) -> None:
        self.n += 1
        elapsed = time.perf_counter() - self.t0
        left = elapsed / self.n * max(self.total - self.n, 0)
        interval = type(self.bar).format_interval
        text = f"{message} ({interval(elapsed)}, about {interval(left)} left)"
        if self.bar.disable:
            self.say(text)
        else:
            self.bar.write(text, file=sys.stderr)
            self.bar.update(1)

    def close(self) -> None:
        self.bar.close()

    def __enter__(self) -> "Steps":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
