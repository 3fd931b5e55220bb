"""Visualisation in Jupyter: the pythreejs 3D skeleton player (``play``, ``play_hit``, ``Player``)."""
from __future__ import annotations

from .player import Player, play, play_hit

__all__ = ["Player", "play", "play_hit"]
