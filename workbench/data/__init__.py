"""Small data tables shipped with the package (copied from the thesis)."""
from __future__ import annotations

from importlib import resources

import pandas as pd


def thesis_motion_classes() -> pd.DataFrame:
    """The thesis's Table 2 (section 4.1): motions per class in its database.

    Columns ``class`` and ``motions``; copied from ``shared/seed/motion_classes.csv``.
    """
    with resources.files(__package__).joinpath("thesis_motion_classes.csv").open() as f:
        return pd.read_csv(f)
