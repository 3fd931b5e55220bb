"""workbench.ops.mirror: left/right mirroring of motions."""
from __future__ import annotations




# ------------------------------------------------------------------------------------------
# mirroring
