"""Rater-acceptance tables (thesis section 4.2, Tables 3 and 4): replay and new studies.

In the thesis four raters ("subjects") mark each assembly O (natural) or X; a table has one
column per query motion (P1..P8 punch, W1..W16 walk), one row per rater holding the number
of assemblies that rater marked O (out of ``rated``, 81 and 168 per query), then

* **Average accepted ratio** of a query: the mean over the raters of each rater's accepted
  ratio ``accepted / rated``. (With every rater rating the same number, as in the thesis,
  this equals the pooled ratio ``sum accepted / sum rated``.) Its 95 % Wilson interval is
  that of the pooled counts (the raters' marks taken as independent trials).
* **The ratio of availability** of a table: the mean over the queries of their average
  accepted ratios (DESIGN.md; with equal ``rated`` it is again the pooled ratio of all marks
  of the table, the share of all rated assemblies that were accepted). Printed percentages
  are whole numbers; a printed value is *flagged* when it is not the recomputed percentage
  rounded half up (decimal rounding, computed exactly on fractions, not banker's rounding).

Replayed from the counts (:func:`workbench.data.thesis_acceptance_counts`) the thesis's
printed averages of P1, P3, P6, W1, W3 and W14 are not their recomputed values rounded;
both availabilities (78 %, 61 %) are.

A new study's tables (:func:`study_tables`) take the final marks of a ratings log
(:mod:`workbench.eval.rating`) and have exactly this form, without printed values. The
automatic rater (:func:`calibrate_thresholds`, :func:`automatic_marks`) marks from the
naturalness metrics: X when any of :data:`AUTO_METRICS` exceeds the :data:`AUTO_PERCENTILE`
(99th) percentile of that metric over the query's source clips on the assembly's rig, the
sources measured exactly as assemblies are
(:meth:`~workbench.eval.rating.StudyAssemblies.calibration_metrics`); by the union bound it
marks at most 5 % of the sources themselves X (:func:`source_acceptance` checks it).
:func:`cohen_kappa` is its agreement with a human rater.

On the corpus (example queries, 200 pairs per query, seed 0) it accepts 58 of 200 punch and
129 of 200 walk assemblies, and 46 of 46 punch and 439 of 456 walk sources. Jerk is the
metric most often exceeded (139 punch, 27 walk assemblies; 74 punch assemblies fail on jerk
alone): most punch assemblies have frames where an arm joint turns further in one frame than
anywhere in the base (limb flips near segment borders), and walk assemblies are about twice
as jerky as their bases throughout; foot skate (45) and border jumps (54 punch) follow.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import pandas as pd

from ..errors import StudyError

#: two-sided 95 % normal quantile (scipy.stats.norm.ppf(0.975))
Z95 = 1.959963984540054
#: the naturalness metrics the automatic rater judges, each "larger is worse"
AUTO_METRICS = ("foot_skate_m_s", "max_penetration_m", "jerk_m_s3", "max_step_deg", "border_jump_deg")
#: the automatic rater's thresholds: this percentile of the sources, per metric; 99 so that
#: by the union bound at most 5 metrics × 1 % = 5 % of the sources themselves fail
AUTO_PERCENTILE = 99.0
#: thresholds are calibrated per query and per rig (the base's skeleton)
AUTO_GROUPS = ("query", "rig")


def wilson_interval(accepted: int | np.ndarray, rated: int | np.ndarray, z: float = Z95
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval ``(low, high)`` (fractions in [0, 1]) of ``accepted / rated``.

    ``(p + z²/2n ± z·sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`` with ``p = accepted / rated``;
    NaN where ``rated`` is 0. Broadcasts over arrays.
    """
    k, n = np.asarray(accepted, dtype=float), np.asarray(rated, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denom = 1.0 + z * z / n
        centre = (p + z * z / (2 * n)) / denom
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return centre - half, centre + half


def round_half_up(value: Fraction | float | int) -> int:
    """``value`` rounded to the nearest integer, halves away from zero for positives
    (82.5 -> 83, 84.4999 -> 84), computed exactly on a Fraction."""
    x = Fraction(value)
    return math.floor(x + Fraction(1, 2)) if x >= 0 else -math.floor(-x + Fraction(1, 2))


@dataclass
class AcceptanceTable:
    """One table of the thesis's form.

    ``accepted``, ``rated``: DataFrames indexed by rater, one column per query (ints; a
    rater who rated nothing of a query has rated 0). ``printed_average``: query -> printed
    percent (replay only); ``printed_availability`` likewise; ``heads``: lines printed above
    the table (e.g. "Retrieved results 81 motion clips").
    """

    name: str
    accepted: pd.DataFrame
    rated: pd.DataFrame
    printed_average: dict[str, int] = field(default_factory=dict)
    printed_availability: int | None = None
    heads: list[str] = field(default_factory=list)

    @property
    def queries(self) -> list[str]:
        return [str(q) for q in self.accepted.columns]

    @property
    def raters(self) -> list[str]:
        return [str(r) for r in self.accepted.index]

    def ratio_fractions(self) -> dict[str, Fraction]:
        """Each query's average accepted ratio, exactly (mean over raters who rated any)."""
        out = {}
        for q in self.queries:
            parts = [Fraction(int(a), int(n)) for a, n in zip(self.accepted[q], self.rated[q]) if int(n) > 0]
            out[q] = sum(parts, Fraction(0)) / len(parts) if parts else Fraction(0)
        return out

    def average_percent(self) -> pd.Series:
        """Recomputed average accepted ratio per query, percent (float)."""
        return pd.Series({q: float(100 * f) for q, f in self.ratio_fractions().items()}, name="average_percent")

    def availability_fraction(self) -> Fraction:
        ratios = [f for q, f in self.ratio_fractions().items() if int(self.rated[q].sum()) > 0]
        return sum(ratios, Fraction(0)) / len(ratios) if ratios else Fraction(0)

    def availability_percent(self) -> float:
        """Recomputed availability: the mean of the queries' average ratios, percent."""
        return float(100 * self.availability_fraction())

    def flagged(self) -> list[str]:
        """Queries whose printed average is not the recomputed percent rounded half up."""
        fr = self.ratio_fractions()
        return [q for q, printed in self.printed_average.items() if round_half_up(100 * fr[q]) != int(printed)]

    def availability_flagged(self) -> bool:
        return (self.printed_availability is not None
                and round_half_up(100 * self.availability_fraction()) != int(self.printed_availability))

    def intervals(self) -> dict[str, Any]:
        """95 % Wilson intervals (percent): ``cells`` (rater x query DataFrames low/high),
        ``average`` (query -> (low, high) of the pooled counts), ``availability``."""
        lo, hi = wilson_interval(self.accepted.to_numpy(), self.rated.to_numpy())
        alo, ahi = wilson_interval(self.accepted.sum().to_numpy(), self.rated.sum().to_numpy())
        vlo, vhi = wilson_interval(int(self.accepted.to_numpy().sum()), int(self.rated.to_numpy().sum()))
        return {"low": pd.DataFrame(100 * lo, index=self.accepted.index, columns=self.accepted.columns),
                "high": pd.DataFrame(100 * hi, index=self.accepted.index, columns=self.accepted.columns),
                "average": {q: (float(100 * a), float(100 * b)) for q, a, b in zip(self.queries, alo, ahi)},
                "availability": (float(100 * vlo), float(100 * vhi))}

    def to_json(self) -> dict[str, Any]:
        ci = self.intervals()
        avg = self.average_percent()
        return {
            "table": self.name, "queries": self.queries, "raters": self.raters,
            "accepted": {q: {r: int(v) for r, v in self.accepted[q].items()} for q in self.queries},
            "rated": {q: {r: int(v) for r, v in self.rated[q].items()} for q in self.queries},
            "average": {q: float(avg[q]) for q in self.queries},
            "average_rounded": {q: round_half_up(100 * f) for q, f in self.ratio_fractions().items()},
            "average_wilson95": ci["average"],
            "printed_average": dict(self.printed_average),
            "availability": self.availability_percent(),
            "availability_wilson95": ci["availability"],
            "printed_availability": self.printed_availability,
            "flagged": self.flagged(),
            "availability_flagged": self.availability_flagged(),
        }

    def to_text(self, columns_per_block: int = 8) -> str:
        """The table in the thesis's layout: queries as columns (in blocks of
        ``columns_per_block``, as the thesis splits Table 4), raters as rows (accepted/rated,
        percent, Wilson 95 %), then the average row recomputed, rounded half up, printed and
        flagged (``!`` where printed ≠ rounded), then the availability."""
        ci = self.intervals()
        fr = self.ratio_fractions()
        flagged = set(self.flagged())
        w, lw = 15, 22
        lines = [self.name, *self.heads]
        for start in range(0, len(self.queries), columns_per_block):
            qs = self.queries[start:start + columns_per_block]
            lines.append("")
            lines.append(" " * lw + "".join(f"{q:>{w}}" for q in qs))
            for r in self.raters:
                cells, cis = [], []
                for q in qs:
                    a, n = int(self.accepted.at[r, q]), int(self.rated.at[r, q])
                    cells.append(f"{a}/{n} {100 * a / n:5.1f}%" if n else "-")
                    cis.append(f"[{ci['low'].at[r, q]:4.1f},{ci['high'].at[r, q]:5.1f}]" if n else "")
                lines.append(f"{_rater_label(r):<{lw}}" + "".join(f"{c:>{w}}" for c in cells))
                lines.append(f"{'  Wilson 95%':<{lw}}" + "".join(f"{c:>{w}}" for c in cis))
            lines.append(f"{'Average accepted ratio':<{lw}}"
                         + "".join(f"{float(100 * fr[q]):>{w - 1}.2f}%" for q in qs))
            lines.append(f"{'  Wilson 95%':<{lw}}" + "".join(
                f"{'[{:.1f},{:.1f}]'.format(*ci['average'][q]):>{w}}" for q in qs))
            lines.append(f"{'  rounded half up':<{lw}}"
                         + "".join(f"{round_half_up(100 * fr[q]):>{w - 1}}%" for q in qs))
            if self.printed_average:
                lines.append(f"{'  printed':<{lw}}" + "".join(
                    f"{str(self.printed_average.get(q, '-')) + '%' + ('!' if q in flagged else ' '):>{w}}" for q in qs))
        avail = self.availability_percent()
        lo, hi = ci["availability"]
        text = f"The ratio of availability: {avail:.2f}% (rounded {round_half_up(100 * self.availability_fraction())}%)"
        text += f", Wilson 95% [{lo:.1f}, {hi:.1f}]"
        if self.printed_availability is not None:
            text += f"; printed {self.printed_availability}%" + (" !" if self.availability_flagged() else "")
        lines += ["", text]
        if self.printed_average:
            lines.append("flagged (printed average != recomputed rounded half up): "
                         + (", ".join(self.flagged()) or "none"))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_text()


def _rater_label(rater: str) -> str:
    return f"Subject {rater[1:]}" if len(rater) > 1 and rater[0] == "S" and rater[1:].isdigit() else rater


# ------------------------------------------------------------------------------------- replay

THESIS_TABLE_NAMES = {3: "Table 3: punch style motions", 4: "Table 4: walk style motions"}


def _table_from_counts(name: str, counts: pd.DataFrame, rater: str = "rater") -> AcceptanceTable:
    """An AcceptanceTable from long counts (rater, query, accepted, rated), queries and
    raters in order of first appearance."""
    queries = list(dict.fromkeys(counts["query"].astype(str)))
    raters = list(dict.fromkeys(counts[rater].astype(str)))
    acc = counts.pivot_table(index=rater, columns="query", values="accepted", aggfunc="sum", fill_value=0)
    rat = counts.pivot_table(index=rater, columns="query", values="rated", aggfunc="sum", fill_value=0)
    acc = acc.reindex(index=raters, columns=queries, fill_value=0).astype(int)
    rat = rat.reindex(index=raters, columns=queries, fill_value=0).astype(int)
    acc.index.name = rat.index.name = None
    acc.columns.name = rat.columns.name = None
    return AcceptanceTable(name, acc, rat)


def replay(counts: pd.DataFrame | None = None) -> list[AcceptanceTable]:
    """Tables 3 and 4 of the thesis rebuilt from its counts (default:
    :func:`workbench.data.thesis_acceptance_counts`), with the printed values beside."""
    if counts is None:
        from ..data import thesis_acceptance_counts

        counts = thesis_acceptance_counts()
    tables = []
    for number, part in counts.groupby("table", sort=True):
        t = _table_from_counts(THESIS_TABLE_NAMES.get(int(number), f"Table {number}"), part, "subject")
        first = part.drop_duplicates("query")
        t.printed_average = {str(q): int(v) for q, v in zip(first["query"], first["printed_average_percent"])}
        t.printed_availability = int(part["printed_availability_percent"].iloc[0])
        kind = "punch" if int(number) == 3 else "walk"
        t.heads = [f"Retrieved results {int(part['retrieved_results'].iloc[0])} motion clips",
                   f"The # of retrieved {kind} motion clips {int(part['retrieved_same_class'].iloc[0])}"]
        tables.append(t)
    return tables


def replay_summary(tables: Sequence[AcceptanceTable] | None = None) -> dict[str, Any]:
    """``flagged``: every query (all tables) whose printed average is not its recomputed one
    rounded half up; ``availability``: recomputed percent per table (keyed "3", "4");
    ``availability_printed`` and ``availability_flagged`` likewise; ``tables``: each
    table's :meth:`AcceptanceTable.to_json`."""
    tables = replay() if tables is None else list(tables)
    key = [t.name.split(":")[0].removeprefix("Table ").strip() for t in tables]
    return {"flagged": [q for t in tables for q in t.flagged()],
            "availability": {k: t.availability_percent() for k, t in zip(key, tables)},
            "availability_printed": {k: t.printed_availability for k, t in zip(key, tables)},
            "availability_flagged": {k: t.availability_flagged() for k, t in zip(key, tables)},
            "sample_sizes": sample_size_readings(tables).to_dict(orient="records"),
            "tables": [t.to_json() for t in tables]}


def sample_size_readings(tables: Sequence[AcceptanceTable] | None = None) -> pd.DataFrame:
    """What the rated numbers per query (81 punch, 168 walk) imply under each reading of the
    thesis: section 4.2 ("n² assembly results when we have n retrieved motion clips ... we
    randomly choose 1/10 retrieved motion clips") and section 1.3 ("n*(n-1) assembly punch
    motions"). One row per (reading, table): the ``n`` it solves for and whether it is a
    whole number; ``fits`` is True for a reading whose n is whole for every table.

    The readings:

    * ``rated = n²`` (all n² assemblies of n sampled clips);
    * ``rated = n(n-1)`` (section 1.3, all ordered pairs of n sampled clips);
    * ``rated = n²/10`` and ``rated = n(n-1)/10`` (1/10 of all assemblies of n clips);
    * ``1/10 of the n retrieved clips as bases, each with all n (n² pairs)``: ``rated = n``
      per base, ``floor(n/10)`` bases -- the queries; it fits when ``n`` equals the table's
      retrieved results and ``floor(n/10)`` its number of queries;
    * the same with ``n(n-1)`` pairs: ``rated = n - 1`` per base.
    """
    tables = replay() if tables is None else list(tables)
    rows = []
    for t in tables:
        rated = int(t.rated.iloc[0, 0])
        retrieved = next((int(h.split()[2]) for h in t.heads if h.startswith("Retrieved results")), None)
        nq = len(t.queries)
        cands = [
            ("n² assemblies of n sampled clips, all rated", "rated = n²", math.sqrt(rated)),
            ("n(n-1) pairs of n sampled clips, all rated (section 1.3)", "rated = n(n-1)",
             (1 + math.sqrt(1 + 4 * rated)) / 2),
            ("1/10 of the n² assemblies of n clips", "rated = n²/10", math.sqrt(10 * rated)),
            ("1/10 of the n(n-1) pairs of n clips", "rated = n(n-1)/10", (1 + math.sqrt(1 + 40 * rated)) / 2),
            ("1/10 of the n retrieved clips as bases, each with all n (n²)", "rated = n, queries = floor(n/10)",
             float(rated)),
            ("1/10 of the n retrieved clips as bases, each with the other n-1 (n(n-1))",
             "rated = n - 1, queries = floor(n/10)", float(rated + 1)),
        ]
        for reading, formula, n in cands:
            whole = abs(n - round(n)) < 1e-9
            note = ""
            if "bases" in formula or "queries" in formula:
                whole = whole and (retrieved is None or round(n) == retrieved) and int(n) // 10 == nq
                note = f"n = {n:g} vs retrieved {retrieved}; floor(n/10) = {int(n) // 10} vs {nq} queries"
            rows.append({"table": t.name.split(":")[0], "rated": rated, "queries": nq, "retrieved": retrieved,
                         "reading": reading, "formula": formula, "n": round(n, 3), "whole": whole, "note": note})
    df = pd.DataFrame(rows)
    df["fits"] = df.groupby("reading")["whole"].transform("all")
    return df


def sample_size_text(tables: Sequence[AcceptanceTable] | None = None) -> str:
    """:func:`sample_size_readings` as text, ending with the reading that fits."""
    df = sample_size_readings(tables)
    lines = ["What the sample sizes imply (rated per query and rater: " +
             ", ".join(f"{t} {r}" for t, r in df.drop_duplicates("table")[["table", "rated"]].itertuples(index=False))
             + ")"]
    for reading, part in df.groupby("reading", sort=False):
        ns = "; ".join(f"{t}: n = {n:g}{'' if w else (' (' + (note or 'not whole') + ')')}" for t, n, w, note in
                       part[["table", "n", "whole", "note"]].itertuples(index=False))
        lines.append(f"  {'FITS ' if part['fits'].iloc[0] else '     '}{reading} [{part['formula'].iloc[0]}]: {ns}")
    fit = df.loc[df["fits"], "reading"].unique()
    lines.append("Reading that fits every table: " + (", ".join(fit) if len(fit) else "none") + ".")
    if any("each with all n" in f for f in fit):
        lines.append("  i.e. n = the retrieved results, n² counts a clip paired with itself, 1/10 of the n clips"
                     " were the bases (the queries), each assembled with all n; section 1.3's n(n-1) would give"
                     " n - 1 per query.")
    return "\n".join(lines)


# --------------------------------------------------------------------------------- new studies

def study_tables(marks: pd.DataFrame) -> list[AcceptanceTable]:
    """Tables of a new study from final marks, in the replay's form: one table per ``table``
    group, its queries as columns, its raters as rows (accepted = marks O, rated = O + X).

    ``marks``: one row per (rater, assembly) with columns ``table``, ``query``, ``rater``,
    ``mark`` ("O" or "X") -- e.g. :func:`workbench.eval.rating.final_marks` of a ratings log.
    """
    need = {"table", "query", "rater", "mark"}
    if not need <= set(marks.columns):
        raise StudyError(f"study_tables: marks need the columns {sorted(need)}, got {list(marks.columns)}")
    bad = ~marks["mark"].isin(["O", "X"])
    if bad.any():
        raise StudyError(f"study_tables: marks must be 'O' or 'X', got {marks.loc[bad, 'mark'].iloc[0]!r}")
    out = []
    m = marks.assign(accepted=(marks["mark"] == "O").astype(int), rated=1)
    for table, part in m.groupby("table", sort=False):
        counts = part.groupby(["rater", "query"], sort=False)[["accepted", "rated"]].sum().reset_index()
        # queries in their first-appearance order across the whole study, not per rater
        counts["query"] = pd.Categorical(counts["query"], categories=list(dict.fromkeys(part["query"])))
        counts = counts.sort_values("query", kind="stable").astype({"query": str})
        t = _table_from_counts(f"{table}", counts)
        t.heads = [f"{int(part['rated'].sum())} marks by {part['rater'].nunique()} rater(s)"]
        out.append(t)
    return out


def cohen_kappa(a: Sequence[str] | pd.Series, b: Sequence[str] | pd.Series) -> float:
    """Cohen's κ of two raters' marks on the same items (two equal-length sequences of
    "O"/"X"): ``(p_o - p_e) / (1 - p_e)``, ``p_o`` the share of items they agree on, ``p_e``
    the agreement expected by chance from each rater's share of O. NaN with no items, or when
    ``p_e`` is 1 (both always gave the same single mark)."""
    x, y = np.asarray(a, dtype=object), np.asarray(b, dtype=object)
    if x.shape != y.shape:
        raise StudyError(f"cohen_kappa: {x.size} marks against {y.size}")
    if x.size == 0:
        return float("nan")
    po = float(np.mean(x == y))
    ox, oy = float(np.mean(x == "O")), float(np.mean(y == "O"))
    pe = ox * oy + (1 - ox) * (1 - oy)
    return float("nan") if pe >= 1.0 else (po - pe) / (1.0 - pe)


def kappa_table(marks: pd.DataFrame, automatic: str = "auto") -> pd.DataFrame:
    """κ of the ``automatic`` rater against each other rater, over the assemblies both marked:
    columns rater, items, agreement, kappa."""
    auto = marks[marks["rater"] == automatic].set_index("assembly_id")["mark"]
    rows = []
    for rater, part in marks[marks["rater"] != automatic].groupby("rater", sort=False):
        h = part.set_index("assembly_id")["mark"]
        both = h.index.intersection(auto.index)
        rows.append({"rater": rater, "items": int(both.size),
                     "agreement": float((h[both] == auto[both]).mean()) if both.size else float("nan"),
                     "kappa": cohen_kappa(h[both].to_numpy(), auto[both].to_numpy())})
    return pd.DataFrame(rows, columns=["rater", "items", "agreement", "kappa"])


def calibrate_thresholds(source_metrics: pd.DataFrame, metrics: Sequence[str] = AUTO_METRICS,
                         percentile: float = AUTO_PERCENTILE, by: str | Sequence[str] | None = AUTO_GROUPS
                         ) -> pd.DataFrame:
    """Thresholds of the automatic rater: per ``by`` group and metric, the ``percentile`` of
    that metric over the group's ``n`` source excerpts, taken as a source value: numpy's
    ``"higher"`` quantile, the sorted values' element ``ceil(percentile / 100 · (n - 1))``
    (with fewer than ``100 / (100 - percentile)`` sources, their maximum). At least
    ``percentile`` % of the sources are at or below it, so fewer than ``100 - percentile`` %
    of them exceed it (a linear interpolation would let the largest of a small group exceed).

    ``source_metrics``: one row per source excerpt measured as assemblies are
    (:meth:`workbench.eval.rating.StudyAssemblies.calibration_metrics`). Default groups
    query and rig: punch and walk sources differ, and the metrics depend on the rig and its
    frame rate (jerk from third differences grows with the rate: on the corpus's punch hits
    the median is 236 m/s³ at 30 fps, 936 at 60, 2555 at 100), while an assembly is on its
    base's rig. NaN metric values are ignored; a metric with no values gets a NaN threshold
    (never judged)."""
    cols = [c for c in metrics if c in source_metrics.columns]
    q = percentile / 100.0
    if by is None:
        return source_metrics[cols].quantile(q, interpolation="higher").to_frame().T
    keys = [by] if isinstance(by, str) else list(by)
    return source_metrics.groupby(keys, sort=False)[cols].quantile(q, interpolation="higher")


def _exceeded(values: pd.DataFrame, thresholds: pd.DataFrame, by: str | Sequence[str] | None, what: str
              ) -> tuple[np.ndarray, list[str]]:
    """Boolean ``(rows, metrics)``: which metric of each row is strictly over its group's
    threshold (NaN on either side: not over), and the metric names."""
    cols = [c for c in thresholds.columns if c in values.columns]
    v = values[cols].to_numpy(float)
    if by is None:
        limit = np.broadcast_to(thresholds[cols].to_numpy(float)[0], v.shape)
    else:
        keys = [by] if isinstance(by, str) else list(by)
        lack = [k for k in keys if k not in values.columns]
        if lack:
            raise StudyError(f"{what}: no column(s) {lack} to pick thresholds by")
        index = (pd.Index(values[keys[0]]) if len(keys) == 1 else pd.MultiIndex.from_frame(values[keys]))
        missing = index.difference(thresholds.index)
        if len(missing):
            raise StudyError(f"{what}: no thresholds for {keys} {list(missing)[:3]}")
        limit = thresholds.loc[index, cols].to_numpy(float)
    with np.errstate(invalid="ignore"):
        return v > limit, cols


def automatic_marks(assembly_metrics: pd.DataFrame, thresholds: pd.DataFrame,
                    by: str | Sequence[str] | None = AUTO_GROUPS, rater: str = "auto") -> pd.DataFrame:
    """The automatic rater's marks: **X when any metric of the assembly exceeds its
    threshold** (strictly greater than the :data:`AUTO_PERCENTILE` percentile of its query's
    sources on its rig, :func:`calibrate_thresholds`), O otherwise; a NaN metric or
    threshold counts as not exceeded. With the default 99th percentile on each of the five
    :data:`AUTO_METRICS`, at most 5 × 1 % = 5 % of the sources themselves would be marked X
    (the union bound; :func:`source_acceptance` measures it).

    ``assembly_metrics``: one row per assembly with assembly_id, table, query, the ``by``
    columns (default query and rig) and the metric columns. Returns assembly_id, table,
    query, rater, mark and ``exceeded`` (the metrics over their threshold, comma-separated).
    """
    over, cols = _exceeded(assembly_metrics, thresholds, by, "automatic_marks")
    names = np.array(cols, dtype=object)
    return pd.DataFrame({
        "assembly_id": assembly_metrics["assembly_id"].to_numpy(),
        "table": assembly_metrics["table"].to_numpy(), "query": assembly_metrics["query"].to_numpy(),
        "rater": rater, "mark": np.where(over.any(axis=1), "X", "O"),
        "exceeded": [",".join(names[row]) for row in over],
    })


def source_acceptance(source_metrics: pd.DataFrame, thresholds: pd.DataFrame,
                      by: str | Sequence[str] | None = AUTO_GROUPS) -> pd.DataFrame:
    """The automatic rule applied to the calibration sources themselves (real motion, taken
    as natural): per query, ``sources``, ``accepted`` (no metric over its threshold), the
    share accepted and, per metric, the share of sources over it -- the rule's false
    rejections, which the percentile bounds."""
    over, cols = _exceeded(source_metrics, thresholds, by, "source_acceptance")
    df = pd.DataFrame(over, columns=cols).assign(query=source_metrics["query"].to_numpy(),
                                                 accepted=~over.any(axis=1))
    g = df.groupby("query", sort=False)
    out = pd.DataFrame({"sources": g.size(), "accepted": g["accepted"].sum()})
    out["share_accepted"] = out["accepted"] / out["sources"]
    for c in cols:
        out[f"over_{c}"] = g[c].mean()
    return out
