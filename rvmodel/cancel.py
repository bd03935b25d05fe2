"""Cancelling a model run: a flag the compiled integrator reads between steps.

:class:`CancelToken` wraps a numpy ``int64`` array of length 1 (``flag``). The integrator
receives that array as its ``stop`` flag and returns early (``STATUS.STOPPED``) when
``flag[0]`` is not zero. A deadline
(``simulate(p, timeout_s=...)``) is a timer that cancels the token with the reason
``"timeout"``. Any thread may call :meth:`CancelToken.cancel`.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["CancelToken", "RunCancelled", "RunTimeout", "STATUS_CANCELLED"]

#: Status the integrator returns when it stopped on the flag (layout.STATUS.STOPPED).
STATUS_CANCELLED = 3


class RunCancelled(RuntimeError):
    """The run was cancelled (its owner went away or a newer request superseded it)."""


class RunTimeout(RunCancelled):
    """The run needed more than its time budget (``timeout_s``)."""

    def __init__(self, message, timeout_s=float("nan")):
        super().__init__(message)
        self.timeout_s = timeout_s


class CancelToken:
    """A cancel flag shared with the compiled integrator.

    >>> token = CancelToken()
    >>> token.cancel()          # from any thread: the run stops after its current step
    >>> token.cancelled, token.reason
    (True, 'cancelled')
    """

    def __init__(self, flag: np.ndarray | None = None):
        # ``flag``: an int64 array of length 1 to use as the flag, e.g. a view of memory
        # shared with another process (a sweep's pool: the parent cancels a running point)
        self.flag = np.zeros(1, dtype=np.int64) if flag is None else flag
        self.reason: str | None = None
        self._lock = threading.Lock()

    def cancel(self, reason: str = "cancelled") -> None:
        """Ask the run to stop; the first reason given is kept."""
        with self._lock:
            if self.reason is None:
                self.reason = reason
            self.flag[0] = 1

    @property
    def cancelled(self) -> bool:
        return bool(self.flag[0])


def timeout_message(timeout_s: float) -> str:
    return f"this case needs more than {timeout_s:g} s; try a smaller clearance, larger inertias or a lower pressure"
