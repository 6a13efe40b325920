"""A small progress bar on stderr for long work (pure; no dependencies).

On a terminal it redraws one line at most 10 times a second; elsewhere (CI logs, pipes) it
prints a line every 10 % so logs stay short. ``Progress(total, label)`` then
``update(done, extra='')`` and ``close()``; usable as a context manager.
"""
from __future__ import annotations

import sys
import time
from typing import Optional, TextIO


class Progress:
    """Progress of ``total`` units of work (seconds simulated, configurations, ...)."""

    def __init__(self, total: float, label: str = '', unit: str = '',
                 stream: Optional[TextIO] = None, enabled: bool = True, width: int = 30):
        self.total = float(total) if total else 0.0
        self.label, self.unit, self.width = label, unit, width
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.start = time.monotonic()
        self._last_draw = 0.0
        self._last_decile = -1
        self.done = 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _line(self, extra: str) -> str:
        frac = min(1.0, self.done / self.total) if self.total > 0 else 0.0
        filled = int(round(frac * self.width))
        bar = '#' * filled + '.' * (self.width - filled)
        elapsed = time.monotonic() - self.start
        total = f'/{self.total:g}' if self.total > 0 else ''
        text = f'{self.label} [{bar}] {frac * 100:5.1f}% {self.done:g}{total}{self.unit} ' \
               f'{elapsed:6.1f} s'
        return text + (f'  {extra}' if extra else '')

    def update(self, done: float, extra: str = '') -> None:
        self.done = float(done)
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if now - self._last_draw >= 0.1:
                self._last_draw = now
                self.stream.write('\r' + self._line(extra))
                self.stream.flush()
        else:
            frac = self.done / self.total if self.total > 0 else 0.0
            decile = int(frac * 10)
            if decile > self._last_decile:
                self._last_decile = decile
                self.stream.write(self._line(extra) + '\n')
                self.stream.flush()

    def close(self, extra: str = '') -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write('\r' + self._line(extra) + '\n')
        elif self._last_decile < 10:
            self.stream.write(self._line(extra) + '\n')
        self.stream.flush()
        self.enabled = False
