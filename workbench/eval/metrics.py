"""Retrieval quality: precision by class, clip-level precision and recall."""
from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from ..errors import TableError


def precision_by_class(hits: pd.DataFrame, target_class: str, label_column: str = "action_class") -> pd.DataFrame:
    """Share of retrieved results that belong to ``target_class``.

    Parameters
    ----------
    hits : a hits table (columns clip_id and ``label_column``).
    target_class : the class the query is meant to find, e.g. ``"punch"``.

    Returns
    -------
    Two rows, ``level`` = "hits" (every retrieved result) and "clips" (distinct clips), with
    columns level, target_class, retrieved, of_target, precision (NaN when nothing was
    retrieved).
    """
    for col in ("clip_id", label_column):
        if col not in hits.columns:
            raise TableError(f"hits: missing column {col!r}")
    is_target = hits[label_column].to_numpy() == target_class
    clips = hits.drop_duplicates("clip_id")
    rows = []
    for level, retrieved, of_target in (
        ("hits", len(hits), int(is_target.sum())),
        ("clips", len(clips), int((clips[label_column].to_numpy() == target_class).sum())),
    ):
        rows.append({"level": level, "target_class": target_class, "retrieved": retrieved,
                     "of_target": of_target, "precision": of_target / retrieved if retrieved else np.nan})
    return pd.DataFrame(rows)


def clip_precision_recall(
    results: Mapping[str, pd.DataFrame],
    labels: Mapping[str, str],
    clips: pd.DataFrame,
    label_column: str = "action_class",
    exclude: Mapping[str, Iterable[str]] | None = None,
) -> pd.DataFrame:
    """Clip-level precision and recall of labelled queries.

    A clip is retrieved by a query when it has at least one hit; it is relevant when its
    ``label_column`` in ``clips`` equals the query's label. Clips listed in ``exclude[query]``
    (typically the clip the query was cut from) count as neither.

    Parameters
    ----------
    results : query name -> its hits table (column clip_id).
    labels : query name -> the class it should retrieve.
    clips : the clips table (clip_id and ``label_column``).

    Returns
    -------
    One row per query (query, label, retrieved, relevant, true_positives, precision, recall;
    precision is NaN when nothing was retrieved, recall NaN when nothing is relevant) and a
    last row ``query = "(mean)"`` with summed counts and the macro-averaged precision and
    recall (NaN entries skipped).
    """
    missing = [q for q in results if q not in labels]
    if missing:
        raise TableError(f"labels: no label for queries {missing}")
    for col in ("clip_id", label_column):
        if col not in clips.columns:
            raise TableError(f"clips: missing column {col!r}")
    all_ids = clips["clip_id"].astype(str).to_numpy()
    all_labels = clips[label_column].to_numpy()
    rows = []
    for name, hits in results.items():
        skip = set(map(str, exclude.get(name, ()))) if exclude else set()
        retrieved = set(hits["clip_id"].astype(str)) - skip
        relevant = set(all_ids[all_labels == labels[name]]) - skip
        tp = len(retrieved & relevant)
        rows.append({"query": name, "label": labels[name], "retrieved": len(retrieved),
                     "relevant": len(relevant), "true_positives": tp,
                     "precision": tp / len(retrieved) if retrieved else np.nan,
                     "recall": tp / len(relevant) if relevant else np.nan})
    table = pd.DataFrame(rows, columns=["query", "label", "retrieved", "relevant", "true_positives",
                                        "precision", "recall"])
    mean = {"query": "(mean)", "label": "", "retrieved": int(table["retrieved"].sum()),
            "relevant": int(table["relevant"].sum()), "true_positives": int(table["true_positives"].sum()),
            "precision": table["precision"].mean(), "recall": table["recall"].mean()}
    return pd.concat([table, pd.DataFrame([mean])], ignore_index=True)
