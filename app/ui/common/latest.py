"""Work a panel does off the GUI callback thread, newest request first:
:class:`Latest`.

A panel that follows the selection but is not what the user looks at (the
Compare tab while a recording is picked in the Recordings tab) should not
make the callback wait. ``Latest.submit(fn)`` runs ``fn`` on the panel's
own thread; a request still waiting when a newer one comes is dropped (only
the newest selection matters).
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from typing import Any


class Latest:
    """One daemon thread running the newest submitted function.

    Parameters
    ----------
    name : str
        The thread's name.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._cond = threading.Condition()
        self._next: Callable[[], Any] | None = None
        self._busy = False
        self._closed = False
        self._thread: threading.Thread | None = None

    def submit(self, fn: Callable[[], Any]) -> bool:
        """Run ``fn()`` soon on the thread; replaces a request not started yet
        (then returns True)."""
        with self._cond:
            if self._closed:
                return False
            replaced = self._next is not None
            self._next = fn
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
                self._thread.start()
            self._cond.notify_all()
            return replaced

    def clear(self) -> None:
        """Drop the request not started yet (the thread goes on)."""
        with self._cond:
            self._next = None
            self._cond.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while self._next is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                fn, self._next = self._next, None
                self._busy = True
            try:
                fn()
            except Exception:  # keep the thread: the next request may work
                traceback.print_exc()
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until nothing is waiting or running (tests); False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._closed or (self._next is None and not self._busy), timeout)

    def close(self) -> None:
        """Drop what waits and end the thread (after the running function)."""
        with self._cond:
            self._closed = True
            self._next = None
            self._cond.notify_all()
