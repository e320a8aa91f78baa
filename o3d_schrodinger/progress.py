"""Progress on stderr for long work: a bar on a terminal, a line every few seconds otherwise.

One mechanism for the pipeline's stages and the commands over folders:

* :func:`stage` marks a stage of ``describe`` (``mesh``, ``gradient``, ``eigen``): it logs the
  stage as it starts (``logging.INFO``: shown by ``o3d-schrodinger -v``) and, when reporting is
  on and the stage took :data:`MIN_SECONDS` or more (:data:`INTERVAL` when stderr is not a
  terminal), prints its time when it ends;
* :class:`Task` counts items of a long stage (pairs converged in the eigen-solve, files of
  ``evaluate`` and ``index``) and shows the count, the time so far and an ETA: on a terminal a
  bar redrawn in place (from :data:`MIN_SECONDS` on), otherwise one line every
  :data:`INTERVAL` seconds (logs and CI), the first after :data:`INTERVAL`, so short work stays
  silent.

Library calls are quiet: reporting is on only inside :func:`reporting` (the command line turns it
on around each command). The switch is a :class:`contextvars.ContextVar`, set and reset by the
``with`` block, so no state outlives it.

Examples
--------
>>> with reporting(enabled=False):
...     with stage("eigen-solve"):
...         pass
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import sys
import time

__all__ = ["Task", "stage", "reporting", "enabled", "MIN_SECONDS", "INTERVAL", "format_seconds"]

log = logging.getLogger("o3d_schrodinger")
#: Work shorter than this prints nothing.
MIN_SECONDS = 2.0
#: Seconds between two progress lines when stderr is not a terminal.
INTERVAL = 5.0

_ON: contextvars.ContextVar = contextvars.ContextVar("o3d_schrodinger_progress", default=False)


@contextlib.contextmanager
def reporting(enabled: bool = True):
    """Report the progress of long stages on stderr inside the ``with`` block (default: quiet).

    Parameters
    ----------
    enabled : bool
        On (the command line) or off inside the block.

    Yields
    ------
    None
    """
    token = _ON.set(bool(enabled))
    try:
        yield
    finally:
        _ON.reset(token)


def enabled() -> bool:
    """Whether reporting is on here.

    Returns
    -------
    bool
        True inside ``reporting(True)``.
    """
    return bool(_ON.get())


def format_seconds(seconds: float) -> str:
    """``"42 s"``, ``"3 min 05 s"`` or ``"1 h 02 min"``.

    Parameters
    ----------
    seconds : float

    Returns
    -------
    str

    Examples
    --------
    >>> format_seconds(42.4), format_seconds(185), format_seconds(3720)
    ('42 s', '3 min 05 s', '1 h 02 min')
    """
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


def _is_tty(stream) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


class Task:
    """Counted progress of ``total`` items: :meth:`update` / :meth:`step`, then :meth:`close`.

    Parameters
    ----------
    label : str
        The words before the count.
    total : int
        How many items.
    enabled : bool, optional
        Report; ``None``: when :func:`reporting` is on.
    bar : bool, optional
        A bar redrawn in place; ``None``: when the stream is a terminal. Otherwise one line every
        ``interval`` seconds.
    stream : file, optional
        Default ``sys.stderr`` (read when the task starts).
    interval, min_seconds : float
        Seconds between lines (no bar), and before anything is shown.
    unit : str
        Word after the count (``"pairs"``, ``"files"``).
    """

    def __init__(self, label: str, total: int, *, enabled: bool | None = None,
                 bar: bool | None = None, stream=None, interval: float = INTERVAL,
                 min_seconds: float = MIN_SECONDS, unit: str = ""):
        self.label, self.total, self.unit = label, max(int(total), 0), unit
        self.enabled = _ON.get() if enabled is None else bool(enabled)
        self.stream = sys.stderr if stream is None else stream
        self.bar = _is_tty(self.stream) if bar is None else bool(bar)
        self.interval, self.min_seconds = float(interval), float(min_seconds)
        self.done, self.extra = 0, ""
        self.fraction: float | None = None
        self.start = time.perf_counter()
        self._last_line: float | None = None   # time of the last line printed (no bar)
        self._drawn = False      # a bar is on the screen

    def eta(self) -> float | None:
        """Seconds left at the pace so far (of ``fraction`` when :meth:`update` was given one,
        else of the items).

        Returns
        -------
        float or None
            None before any progress.
        """
        elapsed = time.perf_counter() - self.start
        if self.fraction is not None:
            if self.fraction <= 0:
                return None
            return elapsed * max(1.0 - self.fraction, 0.0) / self.fraction
        if self.done <= 0 or self.total <= 0:
            return None
        return elapsed * max(self.total - self.done, 0) / self.done

    def text(self) -> str:
        """The progress line (without a bar).

        Returns
        -------
        str
        """
        elapsed = time.perf_counter() - self.start
        eta = self.eta()
        unit = f" {self.unit}" if self.unit else ""
        left = "ETA unknown" if eta is None else f"ETA {format_seconds(eta)}"
        extra = f" ({self.extra})" if self.extra else ""
        return (f"{self.label}: {self.done}/{self.total}{unit}{extra}, "
                f"{format_seconds(elapsed)} elapsed, {left}")

    def update(self, done: int, extra: str = "", fraction: float | None = None) -> None:
        """Record progress and show it when due.

        Parameters
        ----------
        done : int
            Items done so far.
        extra : str
            A short note shown beside the count.
        fraction : float, optional
            The share of the work done, when the items do not pace it (for the ETA).
        """
        self.done, self.extra, self.fraction = int(done), extra, fraction
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.start < self.min_seconds and self.done < self.total:
            return
        if self.bar:
            width = 30
            fill = int(width * min(self.done, self.total) / max(self.total, 1))
            eta = self.eta()
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] "
                              f"{self.done}/{self.total}{' ' + self.extra if self.extra else ''}"
                              f" ({format_seconds(now - self.start)}"
                              f"{'' if eta is None else ', ETA ' + format_seconds(eta)})  ")
            self.stream.flush()
            self._drawn = True
        elif self._last_line is None or now - self._last_line >= self.interval:
            if now - self.start >= max(self.min_seconds, self.interval):  # short work: silent
                self.stream.write(self.text() + "\n")
                self.stream.flush()
                self._last_line = now

    def step(self, n: int = 1, extra: str = "") -> None:
        """``n`` more items done.

        Parameters
        ----------
        n : int
        extra : str
            As for :meth:`update`.
        """
        self.update(self.done + n, extra)

    def break_line(self) -> None:
        """End a drawn bar's line so that a message can follow on its own line."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def close(self) -> None:
        """End the bar's line; without a bar, a last line when earlier ones were printed."""
        if not self.enabled:
            return
        if self._drawn:
            self.break_line()
        elif self._last_line is not None:
            self.stream.write(self.text() + "\n")
            self.stream.flush()


@contextlib.contextmanager
def stage(name: str, detail: str = ""):
    """One stage of the pipeline: logged as it starts; when reporting is on, its time printed
    when it ends, if it took :data:`MIN_SECONDS` or more on a terminal, :data:`INTERVAL` or
    more otherwise (a stage that fails prints nothing: its error is the one line).

    Parameters
    ----------
    name : str
        The stage (``mesh``, ``gradient``, ``eigen``).
    detail : str
        What it does, for the log line.

    Yields
    ------
    None
    """
    log.info("stage %s%s", name, f": {detail}" if detail else "")
    start = time.perf_counter()
    yield
    seconds = time.perf_counter() - start
    log.debug("stage %s took %.3f s", name, seconds)
    if _ON.get() and seconds >= (MIN_SECONDS if _is_tty(sys.stderr) else INTERVAL):
        sys.stderr.write(f"{name}: done in {format_seconds(seconds)}\n"
                         if seconds >= 60 else f"{name}: done in {seconds:.1f} s\n")
        sys.stderr.flush()
