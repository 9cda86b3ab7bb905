"""The two-IMU cross check of a compiled controller (host library or target), as the closed loop reads Python's.

:func:`cwstab.simulate.closed_loop.simulate` records ``controller.estimator.isolation``'s ``mask``,
``isolations`` and ``recoveries`` (:class:`cwstab.estimators.imu.observer.IsolationView` for the Python
controller). :class:`CIsolationView` gives the same three from a function that returns the C's
``(isolated slots, isolations, recoveries)`` (``cwstab_imu_isolation``: ctypes on the host, the PIL's answer on
the target), mapping slot s to IMU ``imus[s]``.
"""

from __future__ import annotations

from collections.abc import Callable


class CIsolationView:
    """``mask`` (bit i: IMU i isolated now), ``isolations``, ``recoveries`` from ``read()``.

    Parameters
    ----------
    read : callable
        Returns ``(slots, isolations, recoveries)``: the isolated slots (bit s) and the counts since init.
    imus : (int, int)
        The IMU of slot 0 and of slot 1 (:attr:`cwstab.estimators.imu.isolation.IsolationParams.imus`).
    """

    def __init__(self, read: Callable[[], tuple[int, int, int]], imus: tuple[int, int]) -> None:
        self._read, self._imus = read, imus

    @property
    def mask(self) -> int:
        """Bit i set while IMU i is isolated."""
        slots = self._read()[0]
        return sum(1 << imu for s, imu in enumerate(self._imus) if (slots >> s) & 1)

    @property
    def isolations(self) -> int:
        """IMU isolations since init."""
        return self._read()[1]

    @property
    def recoveries(self) -> int:
        """Re-admissions of an isolated IMU since init."""
        return self._read()[2]


class CEstimatorView:
    """What the closed loop looks up on a controller's ``estimator``: its ``isolation``."""

    def __init__(self, isolation: CIsolationView) -> None:
        self.isolation = isolation


__all__ = ["CEstimatorView", "CIsolationView"]
