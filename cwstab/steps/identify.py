"""The identify step: test logs → model.toml (+ the identify report directory).

:func:`identify_step` *is* :func:`cwstab.identify.identify_files` (load, identify, write only if everything
succeeded): one signature, so the step cannot drift from the library (it once lacked the ULog options).
``cwstab identify`` calls it.
"""

from __future__ import annotations

from cwstab.identify import identify_files as identify_step

__all__ = ["identify_step"]
