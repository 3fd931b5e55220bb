"""Pure motion operations: every function takes Motions and returns a new Motion.

Nothing here changes its input, opens a database or draws: widgets and notebooks call these
functions, so everything an editor or an assembly does can be tested without a browser.

- :mod:`.mirror` -- left/right mirroring;
- :mod:`.correspond`, :mod:`.align`, :mod:`.adjust`, :mod:`.assemble` -- partial-figure
  assembly (thesis section 3.2): segment correspondence, Bezier / slerp alignment,
  statistical adjustment of the critical joint, splice;
- :mod:`.batch` -- assembly from hits tables (``wb.assemble``, :class:`AssemblyBatch`).
"""
from __future__ import annotations

from .mirror import mirror, mirror_pairs

__all__ = ["mirror", "mirror_pairs"]
