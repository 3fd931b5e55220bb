"""New rater studies: a study definition, its assemblies, a durable ratings log, rater sessions.

* :class:`StudyDefinition` -- name, queries, feature set, pairs per query, seed, raters;
  saved as JSON or YAML (:meth:`StudyDefinition.save`, :meth:`StudyDefinition.load`).
  A study's queries are normally the shipped example queries, punch on the arms and walk on
  the legs: ``[{"example": "punch"}, {"example": "walk"}]`` (``wb.example_queries()``,
  thesis Figs. 21 and 22; :func:`resolve_query`). The alternative
  is a clip excerpt ``{"clip": ID, "frames": [A, B], "figure": "arms"}`` (native frames,
  inclusive; :meth:`~workbench.database.db.MotionDatabase.query_from_clip`). Either has an
  optional ``name`` (default: the example's name, or ``q1``, ``q2`` ...) and ``table``
  (queries sharing a table are its columns, as P1..P8 in the thesis; default: the name); an
  example may also name its ``figure`` (default :data:`EXAMPLE_FIGURES`).
* :class:`StudyAssemblies` -- per query, the hits (``db.search(q, exclude_clip=True)``) and
  an :class:`~workbench.ops.batch.AssemblyBatch` of ``pairs`` (base, donor) pairs drawn with
  the study's seed; each assembly gets a stable id ``<query>-<10 hex>`` (a digest of its
  base and donor hits and figure, so the same study definition on the same database gives the
  same ids).
* :class:`RatingsLog` -- the ratings file, JSON lines of ``study, rater, assembly_id, table,
  query, mark, time``; ``mark`` is ``O``, ``X``, ``skip`` or ``undo`` (undo takes back the
  rater's last O / X / skip still standing: the file is a log, never rewritten). Each record
  is appended with flush + fsync before the call returns (:func:`workbench.durable.append_line`).
  Reading tolerates a torn last line (a crash mid-write: no newline at the end; it was never
  acknowledged and is ignored, and cut off before the next append) and never doubles a mark:
  a rater's final mark of an assembly is the last one standing.
* :class:`RaterSession` -- serves one rater the study's assemblies one at a time in an order
  randomised per rater (seeded by the study seed and the rater's name), blind to the pair's
  metadata (it hands out the motion, never the clips); :meth:`~RaterSession.mark`,
  :meth:`~RaterSession.skip`, :meth:`~RaterSession.undo`; a new session on the same file
  resumes where the rater stopped. Skipped assemblies come back once the others are marked.
"""
from __future__ import annotations

import hashlib
import json
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from os import PathLike
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from ..durable import append_line, atomic_write_text
from ..errors import StudyError

MARKS = ("O", "X")
ACTIONS = ("O", "X", "skip", "undo")
RECORD_FIELDS = ("study", "rater", "assembly_id", "table", "query", "mark", "time")
#: the figure (and feature set) each shipped example query is searched with
#: (``wb.example_queries()``: the punch moves the arms, the walk the legs)
EXAMPLE_FIGURES = {"punch": "arms", "walk": "legs"}


# -------------------------------------------------------------------------------- definition

@dataclass
class StudyDefinition:
    """What a rater study rates.

    Attributes:
        name: the study's name (written into every ratings record).
        queries: query specs (module doc): normally the example punch and walk queries
            ``[{"example": "punch"}, {"example": "walk"}]``; or clip
            excerpts ``{"clip": ID, "frames": [A, B], "figure": "arms" | "legs"}``; each with
            optional ``name``, ``table`` (and, for an example, ``figure``).
        feature_set: the feature set queries are made on (None: the figure's own, ``arms``
            or ``legs``).
        pairs: (base, donor) pairs per query: an int (a number, at most all of them) or a
            float in (0, 1] (that fraction of all same-rig ordered pairs, rounded half up,
            at least 1; the thesis rated 1/10).
        seed: draws the pairs and, with the rater's name, each rater's order.
        raters: the raters' names.
    """

    name: str
    queries: list[dict[str, Any]]
    feature_set: str | None = None
    pairs: int | float = 0.1
    seed: int = 0
    raters: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str = "study definition") -> None:
        """Raise :class:`StudyError` naming the field that is wrong."""
        if not isinstance(self.name, str) or not self.name.strip():
            raise StudyError(f"{where}: field 'name' must be a non-empty string, got {self.name!r}")
        if not isinstance(self.queries, list) or not self.queries:
            raise StudyError(f"{where}: field 'queries' must be a non-empty list")
        for i, q in enumerate(self.queries):
            if not isinstance(q, dict) or ("example" in q) == ("clip" in q):
                raise StudyError(f"{where}: queries[{i}] needs either 'example' or 'clip' (got {q!r})")
            if "example" in q:
                if q["example"] not in EXAMPLE_FIGURES:
                    raise StudyError(f"{where}: queries[{i}].example must be one of {sorted(EXAMPLE_FIGURES)}, "
                                     f"got {q['example']!r}")
                if q.get("figure", "arms") not in ("arms", "legs"):
                    raise StudyError(f"{where}: queries[{i}].figure must be 'arms' or 'legs', got {q['figure']!r}")
            if "clip" in q:
                fr = q.get("frames")
                if (not isinstance(fr, list | tuple) or len(fr) != 2
                        or not all(isinstance(v, int) and not isinstance(v, bool) for v in fr) or fr[0] > fr[1]):
                    raise StudyError(f"{where}: queries[{i}].frames must be [first, last] native frames, got {fr!r}")
                if q.get("figure") not in ("arms", "legs"):
                    raise StudyError(f"{where}: queries[{i}].figure must be 'arms' or 'legs', got {q.get('figure')!r}")
        names = self.query_names()
        if len(set(names)) != len(names):
            raise StudyError(f"{where}: field 'queries': query names repeat: {names}")
        p = self.pairs
        if isinstance(p, bool) or not isinstance(p, int | float) or p <= 0 or (isinstance(p, float) and p > 1):
            raise StudyError(f"{where}: field 'pairs' must be a positive int or a fraction in (0, 1], got {p!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise StudyError(f"{where}: field 'seed' must be an int, got {self.seed!r}")
        if not isinstance(self.raters, list) or not all(isinstance(r, str) and r for r in self.raters):
            raise StudyError(f"{where}: field 'raters' must be a list of names, got {self.raters!r}")

    def query_names(self) -> list[str]:
        return [str(q.get("name") or q.get("example") or f"q{i + 1}") for i, q in enumerate(self.queries)]

    def table_names(self) -> list[str]:
        return [str(q.get("table") or n) for q, n in zip(self.queries, self.query_names())]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def save(self, path: str | PathLike[str]) -> Path:
        """Write as YAML (``.yaml``/``.yml``) or JSON (otherwise), atomically."""
        path = Path(path)
        if path.suffix in (".yaml", ".yml"):
            import yaml

            text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        else:
            text = json.dumps(self.to_dict(), indent=1) + "\n"
        atomic_write_text(path, text)
        return path

    @classmethod
    def load(cls, path: str | PathLike[str]) -> StudyDefinition:
        """Read a definition written by :meth:`save` (or by hand); errors name the file and field."""
        path = Path(path)
        text = path.read_text(encoding="utf-8")
        try:
            if path.suffix in (".yaml", ".yml"):
                import yaml

                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
        except Exception as exc:   # yaml.YAMLError / json.JSONDecodeError: the parser's own message
            raise StudyError(f"{path}: not a study definition: {exc}") from None
        if not isinstance(data, dict):
            raise StudyError(f"{path}: a study definition is a mapping, got {type(data).__name__}")
        unknown = set(data) - {f for f in cls.__dataclass_fields__}
        if unknown:
            raise StudyError(f"{path}: unknown field(s) {sorted(unknown)}")
        for need in ("name", "queries"):
            if need not in data:
                raise StudyError(f"{path}: field {need!r} is missing")
        d = cls.__new__(cls)
        for k, f in cls.__dataclass_fields__.items():
            default = f.default_factory() if callable(f.default_factory) else f.default   # type: ignore[misc]
            setattr(d, k, data.get(k, default))
        d.validate(str(path))
        return d


def resolve_query(db: Any, spec: dict[str, Any], feature_set: str | None = None) -> tuple[Any, str]:
    """``(RetrievalQuery, figure)`` of one query spec (see :class:`StudyDefinition`).

    ``{"example": NAME}``: the shipped example query ``wb.example_queries()[NAME]`` (a
    :class:`~workbench.ops.keyframes.KeyframeSequence`), its motion
    (:meth:`~workbench.ops.keyframes.KeyframeSequence.to_motion`) turned into a query with
    :func:`workbench.retrieval.query.query_from_motion` at the database's analysis rate (the
    call ``db.search`` makes for a Motion); figure :data:`EXAMPLE_FIGURES` ``[NAME]`` unless
    the spec gives ``figure``; the query's feature set ``feature_set`` or the figure's.
    ``{"clip": ID, "frames": [A, B], "figure": F}``: ``db.query_from_clip(ID, feature_set or F, A, B)``.
    """
    if "example" in spec:
        from ..ops.keyframes import example_queries
        from ..retrieval.query import query_from_motion

        examples = example_queries()
        name = spec["example"]
        if name not in examples:
            raise StudyError(f"query {spec!r}: no example query {name!r} (have {sorted(examples)})")
        figure = spec.get("figure") or EXAMPLE_FIGURES.get(name)
        if figure is None:
            raise StudyError(f"query {spec!r}: say which figure example {name!r} moves ('figure': 'arms' | 'legs')")
        motion = examples[name].to_motion()
        query = query_from_motion(motion, feature_set or figure, analysis_fps=db.analysis_fps)
        return query, figure
    fs = feature_set or spec["figure"]
    a, b = spec["frames"]
    return db.query_from_clip(str(spec["clip"]), fs, int(a), int(b)), spec["figure"]


# -------------------------------------------------------------------------------- assemblies

class AssemblySource(Protocol):
    """What a :class:`RaterSession` needs: the study's name and seed, a table with
    ``assembly_id``, ``table``, ``query`` (one row per assembly), and its motions."""

    study: str
    seed: int
    table: pd.DataFrame

    def motion(self, assembly_id: str) -> Any: ...

    def sources(self, assembly_id: str) -> tuple[Any, Any]: ...


def assembly_id(query: str, base: Any, donor: Any, figure: str) -> str:
    """``<query>-<10 hex>``: a digest of the base and donor hits (clip, native frames) and figure."""
    key = "|".join(f"{h['clip_id']}:{int(h['start_frame'])}-{int(h['end_frame'])}" for h in (base, donor))
    return f"{query}-{hashlib.sha1(f'{key}|{figure}'.encode()).hexdigest()[:10]}"


class StudyAssemblies:
    """The assemblies of a study on a database (module doc); ``table`` has one row per
    assembly: assembly_id, table, query, batch (the query's AssemblyBatch row), base_clip,
    donor_clip, rig (the base's skeleton, which the assembly is on) -- metadata a session
    never shows a rater.

    ``pairs`` counts ordered (base, donor) pairs of hits on the same rig (an assembly needs
    one skeleton): with ``n_r`` hits on rig ``r`` there are ``sum_r n_r (n_r - 1)`` of them,
    section 1.3's ``n (n - 1)`` when all hits share a rig; a fraction is of that number."""

    def __init__(self, definition: StudyDefinition, db: Any):
        from ..ops.batch import AssemblyBatch

        self.definition, self.db = definition, db
        self.study, self.seed = definition.name, definition.seed
        self.batches: dict[str, Any] = {}
        self.queries: dict[str, Any] = {}
        self._calibration: pd.DataFrame | None = None
        rigs = db.clips.set_index("clip_id")["skeleton"]
        rows = []
        for spec, name, tname in zip(definition.queries, definition.query_names(), definition.table_names()):
            q, figure = resolve_query(db, spec, definition.feature_set)
            hits = db.search(q, exclude_clip=True)
            all_pairs = AssemblyBatch(db, hits, figure, query=q, same_rig_only=True)
            p = definition.pairs
            from .study import round_half_up

            k = int(p) if isinstance(p, int) else max(1, round_half_up(p * len(all_pairs)))
            batch = all_pairs if k >= len(all_pairs) else AssemblyBatch(
                db, hits, figure, query=q, same_rig_only=True, pairs=k, seed=definition.seed)
            self.batches[name], self.queries[name] = batch, q
            h = batch.hits
            for i, (b, d) in enumerate(zip(batch.table["base"], batch.table["donor"])):
                rows.append({"assembly_id": assembly_id(name, h.iloc[int(b)], h.iloc[int(d)], figure),
                             "table": tname, "query": name, "batch": i,
                             "base_clip": h["clip_id"].iloc[int(b)], "donor_clip": h["clip_id"].iloc[int(d)],
                             "rig": str(rigs[h["clip_id"].iloc[int(b)]])})
        self.table = pd.DataFrame(rows, columns=["assembly_id", "table", "query", "batch", "base_clip", "donor_clip",
                                                 "rig"])
        if self.table["assembly_id"].duplicated().any():
            raise StudyError(f"study {self.study!r}: two assemblies share an id (the same pair twice?)")
        self._row = {a: (q, int(i)) for a, q, i in zip(self.table["assembly_id"], self.table["query"],
                                                        self.table["batch"])}

    def __len__(self) -> int:
        return len(self.table)

    def _where(self, aid: str) -> tuple[Any, int]:
        try:
            q, i = self._row[aid]
        except KeyError:
            raise StudyError(f"study {self.study!r} has no assembly {aid!r}") from None
        return self.batches[q], i

    def motion(self, aid: str) -> Any:
        """The assembled Motion."""
        batch, i = self._where(aid)
        return batch[i]

    def sources(self, aid: str) -> tuple[Any, Any]:
        """(base, donor) Motions over the frames the assembly used (the base hit's frames,
        the donor's corresponding frames)."""
        batch, i = self._where(aid)
        corr = batch.correspondence(i)
        b = batch.parts(batch.table["base_clip"].iloc[i]).motion
        d = batch.parts(batch.table["donor_clip"].iloc[i]).motion
        kb, kd = corr.base_knots, np.round(corr.donor_knots).astype(int)
        return b.slice(int(kb[0]), int(kb[-1]) + 1), d.slice(int(kd[0]), int(kd[-1]) + 1)

    def metrics(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Naturalness metrics (:func:`workbench.naturalness`) of every assembly and of its two
        sources: ``(assembly_metrics, source_metrics)``, each with assembly_id, table, query,
        rig (the base's skeleton); sources also ``role`` (base / donor).

        An assembly is measured by :func:`excerpt_metrics` over its frames (the base hit's,
        first to last knot), on the figure's joints of the base's rig, borders at the base's
        inner knots; its base exactly so over the same frames. The donor is measured over the
        frames it gave, at its own timing and length (before the time warp), so its row is for
        looking at, not for calibrating (see :meth:`calibration_metrics`)."""
        res, src = [], []
        for aid, tname, qname, rig in zip(self.table["assembly_id"], self.table["table"], self.table["query"],
                                          self.table["rig"]):
            batch, i = self._where(aid)
            corr = batch.correspondence(i)
            bp = batch.parts(batch.table["base_clip"].iloc[i])
            dp = batch.parts(batch.table["donor_clip"].iloc[i])
            joints, _ = batch.joints(bp)
            djoints, _ = batch.joints(dp)
            kb, kd = corr.base_knots, np.round(corr.donor_knots).astype(int)
            key = {"assembly_id": aid, "table": tname, "query": qname, "rig": rig}
            res.append({**key, **excerpt_metrics(batch[i], kb - kb[0], joints)})
            src.append({**key, "role": "base", **excerpt_metrics(bp.motion, kb, joints)})
            src.append({**key, "role": "donor", **excerpt_metrics(dp.motion, kd, djoints)})
        return pd.DataFrame(res), pd.DataFrame(src)

    def calibration_metrics(self) -> pd.DataFrame:
        """The source distribution the automatic rater is calibrated on: every hit of every
        query (the clips its assemblies are drawn from), measured exactly as an assembly with
        that hit as its base is measured (:func:`excerpt_metrics`: the same frames -- the hit's
        first to last knot, so the same excerpt length --, the same figure joints of the same
        rig, borders at the same inner knots). One row per hit: table, query, hit (row in the
        query's hits), clip_id, rig, the metrics. Computed once per StudyAssemblies."""
        if self._calibration is None:
            rigs = self.db.clips.set_index("clip_id")["skeleton"]
            rows = []
            for qname, tname in zip(self.definition.query_names(), self.definition.table_names()):
                batch = self.batches[qname]
                for r, clip in enumerate(batch.hits["clip_id"].astype(str)):
                    parts = batch.parts(clip)
                    joints, _ = batch.joints(parts)
                    rows.append({"table": tname, "query": qname, "hit": r, "clip_id": clip, "rig": str(rigs[clip]),
                                 **excerpt_metrics(parts.motion, batch.knots(r), joints)})
            self._calibration = pd.DataFrame(rows)
        return self._calibration


def excerpt_metrics(motion: Any, knots: np.ndarray, joints: Sequence[int]) -> dict[str, Any]:
    """:func:`workbench.naturalness` of ``motion`` over native frames ``knots[0] .. knots[-1]``
    (inclusive), on ``joints``, borders at the inner knots: the one measurement shared by
    assemblies (``knots`` relative to their first frame), their bases and the calibration
    sources."""
    from .naturalness import naturalness

    k = np.asarray(knots, dtype=np.int64)
    excerpt = motion.slice(int(k[0]), int(k[-1]) + 1)
    return dict(naturalness(excerpt, joints=joints, borders=k[1:-1] - k[0]).to_dict())


# ------------------------------------------------------------------------------- ratings log

class _RaterState:
    """One rater's standing actions: a stack of (assembly_id, action, record); ``undo`` pops."""

    def __init__(self) -> None:
        self.stack: list[tuple[str, str, dict[str, Any]]] = []
        self._standing: dict[str, int] = {}          # assembly -> stack depth of its last action

    def apply(self, record: dict[str, Any]) -> None:
        if record["mark"] == "undo":
            if self.stack:
                self.stack.pop()
                self._reindex()
        else:
            self.stack.append((record["assembly_id"], record["mark"], record))
            self._standing[record["assembly_id"]] = len(self.stack) - 1

    def _reindex(self) -> None:
        self._standing = {}
        for depth, (aid, _, _) in enumerate(self.stack):
            self._standing[aid] = depth

    def final(self) -> dict[str, tuple[str, dict[str, Any]]]:
        """assembly -> (its last standing action, that record)."""
        return {aid: (self.stack[d][1], self.stack[d][2]) for aid, d in self._standing.items()}


class RatingsLog:
    """The durable ratings file of a study (JSON lines; module doc)."""

    def __init__(self, path: str | PathLike[str]):
        self.path = Path(path)

    def append(self, study: str, rater: str, assembly_id: str, mark: str, table: str = "", query: str = "",
               time: str | None = None) -> dict[str, Any]:
        """Append one record (flushed and fsynced before this returns) and return it."""
        if mark not in ACTIONS:
            raise StudyError(f"{self.path}: mark must be one of {ACTIONS}, got {mark!r}")
        record = {"study": study, "rater": rater, "assembly_id": assembly_id, "table": table, "query": query,
                  "mark": mark, "time": time or datetime.now(UTC).isoformat(timespec="milliseconds")}
        append_line(self.path, json.dumps(record, ensure_ascii=False, separators=(",", ":")))
        return record

    def records(self) -> list[dict[str, Any]]:
        """Every complete record in file order. A last line without its newline (torn by a
        crash mid-write) is ignored; any other line that is not a record raises
        :class:`StudyError` naming the file and line."""
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete = lines[:-1]                   # the part after the last newline is torn (or empty)
        out = []
        for no, raw in enumerate(complete, start=1):
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise StudyError(f"{self.path}, line {no}: not a ratings record ({exc})") from None
            if not isinstance(rec, dict) or not set(RECORD_FIELDS) - {"table", "query"} <= set(rec):
                raise StudyError(f"{self.path}, line {no}: a ratings record needs {list(RECORD_FIELDS)}")
            if rec["mark"] not in ACTIONS:
                raise StudyError(f"{self.path}, line {no}: mark {rec['mark']!r} is not one of {ACTIONS}")
            out.append(rec)
        return out

    def states(self, study: str | None = None) -> dict[tuple[str, str], _RaterState]:
        """(study, rater) -> that rater's standing actions."""
        states: dict[tuple[str, str], _RaterState] = {}
        for rec in self.records():
            if study is not None and rec["study"] != study:
                continue
            states.setdefault((rec["study"], rec["rater"]), _RaterState()).apply(rec)
        return states

    def final_marks(self, study: str | None = None) -> pd.DataFrame:
        """One row per (study, rater, assembly) with a standing O or X: its last mark."""
        rows = []
        for (st, rater), state in self.states(study).items():
            for aid, (action, rec) in state.final().items():
                if action in MARKS:
                    rows.append({"study": st, "rater": rater, "assembly_id": aid, "table": rec.get("table", ""),
                                 "query": rec.get("query", ""), "mark": action, "time": rec["time"]})
        return pd.DataFrame(rows, columns=list(RECORD_FIELDS))


def final_marks(path: str | PathLike[str], study: str | None = None) -> pd.DataFrame:
    """:meth:`RatingsLog.final_marks` of the ratings file ``path``."""
    return RatingsLog(path).final_marks(study)


def rater_order(n: int, seed: int, rater: str) -> np.ndarray:
    """The order ``(n,)`` in which ``rater`` sees a study's ``n`` assemblies: a permutation
    drawn from ``numpy.random.default_rng([seed, crc32(rater)])`` (stable across runs)."""
    return np.random.default_rng([int(seed), zlib.crc32(rater.encode("utf-8"))]).permutation(n)


# ---------------------------------------------------------------------------------- sessions

class RaterSession:
    """One rater rating a study's assemblies (module doc); no widgets.

    Args:
        assemblies: the study's assemblies (:class:`StudyAssemblies`, or anything with
            ``study``, ``seed``, ``table`` and ``motion``/``sources``).
        ratings: the ratings file (created on the first mark; its folder must exist).
        rater: the rater's name.
    """

    def __init__(self, assemblies: AssemblySource, ratings: str | PathLike[str], rater: str):
        if not isinstance(rater, str) or not rater:
            raise StudyError(f"rater must be a non-empty name, got {rater!r}")
        self.assemblies, self.rater = assemblies, rater
        self.study = assemblies.study
        self.log = RatingsLog(ratings)
        t = assemblies.table
        ids = t["assembly_id"].astype(str).to_numpy()
        self.order = [str(a) for a in ids[rater_order(len(ids), assemblies.seed, rater)]]
        self._meta = {str(a): (str(tb), str(q)) for a, tb, q in zip(ids, t["table"], t["query"])}
        self._state = self.log.states(self.study).get((self.study, rater), _RaterState())
        unknown = set(self._state.final()) - set(self._meta)
        if unknown:
            raise StudyError(f"{self.log.path}: rater {rater!r} marked assemblies not in study "
                             f"{self.study!r}: {sorted(unknown)[:3]}")

    # what the rater sees -------------------------------------------------------------
    @property
    def total(self) -> int:
        return len(self.order)

    def standing(self) -> dict[str, str]:
        """assembly -> the rater's standing action (O, X or skip)."""
        return {aid: action for aid, (action, _) in self._state.final().items()}

    @property
    def marked(self) -> int:
        """Assemblies with a standing O or X."""
        return sum(1 for a in self.standing().values() if a in MARKS)

    @property
    def done(self) -> bool:
        return self.marked == self.total

    @property
    def can_undo(self) -> bool:
        """Whether the rater has an O / X / skip standing that :meth:`undo` would take back."""
        return bool(self._state.stack)

    @property
    def position(self) -> int:
        """1-based number of the current assembly among the marked ones + 1 (for "k of N")."""
        return min(self.marked + 1, self.total)

    @property
    def current(self) -> str | None:
        """The assembly to rate now: the first in the rater's order with no standing action,
        else the first skipped one; None when all are marked."""
        standing = self.standing()
        for aid in self.order:
            if aid not in standing:
                return aid
        for aid in self.order:
            if standing.get(aid) == "skip":
                return aid
        return None

    def motion(self) -> Any:
        """The current assembly's Motion (None when done)."""
        aid = self.current
        return None if aid is None else self.assemblies.motion(aid)

    def sources(self) -> tuple[Any, Any] | None:
        """The current assembly's (base, donor) Motions, for showing beside it."""
        aid = self.current
        return None if aid is None else self.assemblies.sources(aid)

    # what the rater does -------------------------------------------------------------
    def _act(self, action: str, aid: str | None) -> dict[str, Any]:
        if aid is None:
            raise StudyError(f"rater {self.rater!r}: every assembly of {self.study!r} is marked")
        table, query = self._meta.get(aid, ("", ""))
        rec = self.log.append(self.study, self.rater, aid, action, table, query)
        self._state.apply(rec)
        return rec

    def mark(self, mark: str) -> dict[str, Any]:
        """Mark the current assembly ``"O"`` (natural) or ``"X"`` (case-insensitive);
        appended to the ratings file before this returns. Returns the record."""
        m = str(mark).upper()
        if m not in MARKS:
            raise StudyError(f"mark must be 'O' or 'X', got {mark!r}")
        return self._act(m, self.current)

    def skip(self) -> dict[str, Any]:
        """Put the current assembly back (it comes again once the others are marked)."""
        return self._act("skip", self.current)

    def undo(self) -> dict[str, Any] | None:
        """Take back the rater's last standing O / X / skip (an ``undo`` record); that
        assembly is current again. None when there is nothing to undo."""
        if not self._state.stack:
            return None
        aid = self._state.stack[-1][0]
        return self._act("undo", aid)

    def key(self, key: str) -> dict[str, Any] | None:
        """One keyboard shortcut: ``o`` / ``x`` mark, ``s`` skip, ``u`` undo (others: None)."""
        k = key.strip().lower()[-1:] if key.strip() else ""
        if k in ("o", "x"):
            return self.mark(k) if not self.done else None
        if k == "s":
            return self.skip() if not self.done else None
        if k == "u":
            return self.undo()
        return None


def rate_automatically(assemblies: StudyAssemblies, ratings: str | PathLike[str], rater: str = "auto",
                       percentile: float | None = None) -> pd.DataFrame:
    """Rate every assembly with the automatic rater and append its marks to ``ratings`` as
    rater ``rater`` (in the session's order, resuming like a person).

    Thresholds: :func:`~workbench.eval.study.calibrate_thresholds` of
    :meth:`StudyAssemblies.calibration_metrics` per query and rig, at ``percentile``
    (default :data:`~workbench.eval.study.AUTO_PERCENTILE`); marks:
    :func:`~workbench.eval.study.automatic_marks` (X when any metric exceeds its threshold).
    Returns the marks with the metrics exceeded."""
    from .study import AUTO_PERCENTILE, automatic_marks, calibrate_thresholds

    res, _ = assemblies.metrics()
    thresholds = calibrate_thresholds(assemblies.calibration_metrics(),
                                      percentile=AUTO_PERCENTILE if percentile is None else percentile)
    marks = automatic_marks(res, thresholds, rater=rater).set_index("assembly_id")
    session = RaterSession(assemblies, ratings, rater)
    while not session.done:
        session.mark(str(marks.at[session.current, "mark"]))
    return marks.reset_index()


def sessions(definition: StudyDefinition, assemblies: AssemblySource, ratings: str | PathLike[str]
             ) -> dict[str, RaterSession]:
    """One session per rater of ``definition`` on the same ratings file."""
    return {r: RaterSession(assemblies, ratings, r) for r in definition.raters}


__all__: Sequence[str] = ["EXAMPLE_FIGURES", "StudyDefinition", "StudyAssemblies", "RatingsLog",
                          "RaterSession", "final_marks", "rater_order", "rate_automatically", "resolve_query",
                          "assembly_id", "excerpt_metrics", "sessions"]
