"""Visualisation in Jupyter: the pythreejs 3D skeleton player (``play``, ``Player``)."""
from __future__ import annotations

from .player import Player, play

__all__ = ["Player", "play"]
