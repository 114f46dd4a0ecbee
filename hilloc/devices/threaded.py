"""What every device reader shares: a thread, a stop event, a bounded queue, health counters.

A reader subclasses ``DeviceReader`` and implements ``_connect_and_read``, which opens
its device, reads until it fails or ``self._stop`` is set, and cleans up. The base runs
it in a loop: any exception is recorded in ``health().last_error`` and the device is
tried again after ``reconnect_delay_s``, so a reader survives its device going away.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from dataclasses import fields
from typing import Generic, TypeVar

Frame = TypeVar("Frame")


class DeviceReader(Generic[Frame]):
    """Base of the threaded readers. ``frames`` keeps the newest ``queue_size`` frames."""

    def __init__(self, name: str, health, queue_size: int, reconnect_delay_s: float) -> None:
        self.frames: queue.Queue[Frame] = queue.Queue(maxsize=queue_size)
        self.reconnect_delay_s = reconnect_delay_s
        self._name = name
        self._stop = threading.Event()
        self._health_type = type(health)
        self._fields = {f.name: getattr(health, f.name) for f in fields(health)}
        self._health_lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self):
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the thread to stop and wait for it (the device is closed on the way out)."""
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=timeout_s)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def health(self):
        """A snapshot of the counters (a frozen dataclass)."""
        with self._health_lock:
            return self._health_type(**self._fields)

    def _count(self, **changes) -> None:
        """Add to integer counters; set the other fields (cheap: called per chunk read)."""
        with self._health_lock:
            fields = self._fields
            for k, v in changes.items():
                if isinstance(v, int) and not isinstance(v, bool):
                    fields[k] += v
                else:
                    fields[k] = v

    def _put_newest(self, frame: Frame) -> bool:
        """Queue a frame, dropping the oldest when full; returns whether one was dropped."""
        try:
            self.frames.put_nowait(frame)
            return False
        except queue.Full:
            with contextlib.suppress(queue.Empty):
                self.frames.get_nowait()
            self.frames.put_nowait(frame)
            return True

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._connect_and_read()
            except Exception as e:  # noqa: BLE001 - a reader survives whatever its device does
                self._count(last_error=f"{type(e).__name__}: {e}")
            self._stop.wait(self.reconnect_delay_s)

    def _connect_and_read(self) -> None:
        raise NotImplementedError
