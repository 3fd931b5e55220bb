"""Pure motion operations: every function takes Motions and returns a new Motion.

Nothing here changes its input, opens a database or draws: widgets and notebooks call these
functions, so everything an editor or an assembly does can be tested without a browser.

- :mod:`.mirror` -- left/right mirroring.
"""
from __future__ import annotations

from .mirror import mirror, mirror_pairs

__all__ = ["mirror", "mirror_pairs"]
