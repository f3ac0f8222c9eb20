"""Progress on stderr: tqdm bars and timed status lines (silent when disabled)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Progress bars (tqdm) and status lines on stderr; silent when disabled."""

    def __init__(self, enabled: bool | None = None, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self._bars: dict = {}

    def bar(self, label: str, total: int):
        """A callback ``(done, total)`` that drives one tqdm bar."""
        if not self.enabled:
            return lambda done, n: None
        from tqdm import tqdm

        bar = tqdm(total=total, desc=label, file=self.stream, leave=True, unit="run",
                   dynamic_ncols=True)
        self._bars[id(bar)] = bar

        def update(done, n):
            if n != bar.total:
                bar.total = n
            bar.update(done - bar.n)
            if done >= n:
                bar.close()
                self._bars.pop(id(bar), None)

        return update

    def close(self) -> None:
        """Close the bars still open (e.g. on Ctrl-C), so a message after them starts a line."""
        while self._bars:
            self._bars.popitem()[1].close()

    def note(self, text: str) -> None:
        if self.enabled:
            el = time.perf_counter() - self.t0
            self.stream.write(f"[{el:6.1f} s] {text}\n")
            self.stream.flush()
