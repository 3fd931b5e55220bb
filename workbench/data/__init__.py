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


def thesis_acceptance_counts() -> pd.DataFrame:
    """The thesis's rater-acceptance counts (section 4.2, Tables 3 and 4), one row per query
    and rater.

    Columns ``table`` (3 punch, 4 walk), ``query`` (P1..P8, W1..W16), ``subject`` (S1..S4),
    ``accepted`` (marks O), ``rated``, ``printed_average_percent`` (the query's printed
    "Average accepted ratio"), ``printed_availability_percent`` (the table's printed "ratio of
    availability"), ``retrieved_results`` and ``retrieved_same_class`` (the table heads);
    copied from ``shared/seed/acceptance_tables.csv`` (the file's header comment cites it).
    """
    with resources.files(__package__).joinpath("thesis_tables.csv").open() as f:
        return pd.read_csv(f, comment="#")
