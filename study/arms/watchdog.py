"""A watchdog every arm backend uses: it trips when commands stop arriving.

It takes the time explicitly (simulation time or a monotonic clock), so the same logic
serves the MuJoCo arm and hardware adapters.
"""

from __future__ import annotations

import math


class Watchdog:
    """Trips when no :meth:`kick` happened for more than ``timeout`` seconds.

    Not armed until the first kick: an arm that was never commanded is not "silent", it is
    idle (and holds itself). Once tripped it stays tripped until :meth:`reset`.
    """

    def __init__(self, timeout: float) -> None:
        if not math.isfinite(timeout) or timeout <= 0:
            raise ValueError(f"watchdog timeout must be a positive number of seconds, "
                             f"got {timeout}")
        self.timeout = float(timeout)
        self._last_kick: float | None = None
        self._tripped = False

    @property
    def tripped(self) -> bool:
        return self._tripped

    @property
    def armed(self) -> bool:
        return self._last_kick is not None

    def kick(self, now: float) -> None:
        """A command arrived at time ``now`` (s)."""
        self._last_kick = now

    def check(self, now: float) -> bool:
        """True once ``now - last kick > timeout``; stays True until :meth:`reset`."""
        if not self._tripped and self._last_kick is not None:
            # 1 ns of slack: a period of exactly ``timeout`` must not trip on rounding
            self._tripped = now - self._last_kick > self.timeout + 1e-9
        return self._tripped

    def reset(self) -> None:
        """Disarm and clear (after the arm was recovered)."""
        self._last_kick = None
        self._tripped = False
