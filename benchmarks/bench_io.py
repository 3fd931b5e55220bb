"""BVH parse and forward-kinematics speed: workbench against pybvh and upc-pymotion.

On ``../shared/mocap/cmu_bfa_m21/content_box-1.bvh`` with its frame block repeated to about
``--frames`` frames (the repeated file is built in a temporary directory and deleted
afterwards), each library parses the file and then computes the world positions of every
joint on every frame. Parse and FK are timed separately, FK starting from the library's
freshly parsed object and including whatever conversion it needs from that form:

* workbench: ``wb.load_motion(path)``, then ``motion.global_positions()``;
* pybvh: ``pybvh.read_bvh_file(path)``, then ``bvh.joint_positions()`` (FK of every node,
  end sites dropped; computed cold, its cache is empty on a fresh object);
* upc-pymotion: ``pymotion.io.bvh.BVH().load(path)``, then ``get_data()`` (Euler angles to
  quaternions) and ``pymotion.ops.skeleton_np.fk``.

Runs are interleaved (workbench, pybvh, upc-pymotion, then again) and medians reported; the
largest position difference of each library from workbench is printed as an agreement check.
Then parse + FK over every BVH and AMC file of ``../shared/mocap`` (frame-rate overrides
from ``data_manifest.yaml``, e.g. 100 fps for the karate files), reported as frames/s and as
``corpus_ratio``: the corpus frames/s over the big file's parse + FK frames/s, same run (a
corpus of short takes should read nearly as fast as one long file): each corpus pass is
paired with a big-file run just before it and the median of the pairs' ratios reported
(``corpus_ratio_vs_table`` is the median pass over the table's big-file figure). Last, pybvh and
upc-pymotion on every corpus BVH file they can read (their failures caught and counted),
beside workbench on the same files.

Usage: ``python benchmarks/bench_io.py [--runs 5] [--frames 28000] [--corpus-runs 3] [--json]``.
Targets: parse >= 1.5x and FK >= 2x pybvh's frames/s, same file, same run;
corpus_ratio >= 0.5.
"""
from __future__ import annotations

import gc
import importlib.metadata
import re
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402

common.ensure_repo_on_path()
import workbench as wb  # noqa: E402

SOURCE_FILE = Path("cmu_bfa_m21") / "content_box-1.bvh"
PARSE_TARGET = 1.5
FK_TARGET = 2.0
_FRAMES_LINES_RE = re.compile(rb"^[ \t]*Frames[ \t]*:[^\n]*\n([ \t]*Frame[ \t]+Time[ \t]*:[^\n]*\n)", re.M)


def build_repeated_bvh(source: Path, target_frames: int, out_dir: Path) -> tuple[Path, int]:
    """Write ``source`` with its frame lines repeated to about ``target_frames`` frames.

    Returns ``(path, frames)``; the repeat count is the nearest whole number (at least 1).
    """
    data = source.read_bytes()
    match = _FRAMES_LINES_RE.search(data)
    if match is None:
        raise ValueError(f"{source}: no 'Frames:' / 'Frame Time:' lines")
    lines = [line for line in data[match.end():].splitlines() if line.strip()]
    repeats = max(1, round(target_frames / len(lines)))
    frames = repeats * len(lines)
    block = b"\n".join(lines) + b"\n"
    path = out_dir / f"{source.stem}_x{repeats}.bvh"
    with open(path, "wb") as f:
        f.write(data[:match.start()])
        f.write(b"Frames: %d\n" % frames)
        f.write(match.group(1).rstrip(b"\r\n") + b"\n")
        for _ in range(repeats):
            f.write(block)
    return path, frames


# ----------------------------------------------------------------------------------------
# the three libraries: each case parses, then runs FK, and keeps the last positions
# ----------------------------------------------------------------------------------------
class Case:
    """One library: ``run()`` times parse and FK once and keeps the positions and joint names."""

    name = ""

    def __init__(self, path: Path):
        self.path = path
        self.positions: np.ndarray | None = None
        self.joint_names: list[str] = []

    def parse(self):
        """Read ``self.path`` into the library's own object."""
        raise NotImplementedError

    def fk(self, parsed) -> np.ndarray:
        """World positions ``(F, J, 3)`` of every joint from the parsed object (sets joint_names)."""
        raise NotImplementedError

    def warm_up(self, path: Path) -> None:
        """Parse and FK once, untimed (imports, first-call set-up such as thread pools)."""
        saved, self.path = self.path, path
        try:
            self.fk(self.parse())
        finally:
            self.path = saved

    def run(self) -> dict[str, float]:
        parsed, t_parse = common.timed(self.parse)
        positions, t_fk = common.timed(lambda: self.fk(parsed))
        self.positions = positions
        return {"parse": t_parse, "fk": t_fk}


class WorkbenchCase(Case):
    name = f"workbench {wb.__version__}"

    def parse(self):
        return wb.load_motion(self.path)

    def fk(self, motion):
        self.joint_names = motion.joint_names
        return motion.global_positions()


class PybvhCase(Case):
    name = f"pybvh {importlib.metadata.version('pybvh')}"

    def __init__(self, path: Path):
        super().__init__(path)
        import pybvh

        self.pybvh = pybvh

    def parse(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # its world-up inference may warn
            return self.pybvh.read_bvh_file(self.path)

    def fk(self, bvh):
        self.joint_names = list(bvh.joint_names)
        return bvh.joint_positions()


class PymotionCase(Case):
    name = f"upc-pymotion {importlib.metadata.version('upc-pymotion')}"

    def __init__(self, path: Path):
        super().__init__(path)
        from pymotion.io.bvh import BVH
        from pymotion.ops import skeleton_np

        self.bvh_class = BVH
        self.skeleton_np = skeleton_np

    def parse(self):
        bvh = self.bvh_class()
        bvh.load(str(self.path))
        return bvh

    def fk(self, bvh):
        self.joint_names = [str(n) for n in bvh.data["names"]]
        rots, local_pos, parents, offsets, _, _ = bvh.get_data()
        positions, _ = self.skeleton_np.fk(rots, local_pos[..., 0, :], offsets, parents)
        return positions


def max_difference(case: Case, reference: Case) -> float:
    """Largest absolute position difference (file units) from the reference, joints by name."""
    if case.positions is None or reference.positions is None:
        return float("nan")
    if case.positions.shape[0] != reference.positions.shape[0]:
        return float("inf")
    index = [reference.joint_names.index(n) for n in case.joint_names]
    return float(np.max(np.abs(case.positions - reference.positions[:, index])))


# ----------------------------------------------------------------------------------------
# corpus
# ----------------------------------------------------------------------------------------
def corpus_files(root: Path) -> tuple[list[Path], str | None]:
    """Every BVH and AMC file under ``root`` (AMC only when the reader exists), and a note."""
    files = sorted(root.rglob("*.bvh"))
    amc = sorted(root.rglob("*.amc"))
    note = None
    try:
        import workbench.io.asfamc  # noqa: F401
    except ImportError as exc:
        note = f"{len(amc)} AMC files skipped: workbench.io.asfamc not importable ({exc})"
        amc = []
    return files + amc, note


def fps_overrides(repo_root: Path) -> dict[str, float]:
    """Source folder -> ``fps_override`` from ``data_manifest.yaml`` (non-null ones only)."""
    manifest = repo_root / "data_manifest.yaml"
    if not manifest.exists():
        return {}
    import yaml

    sources = (yaml.safe_load(manifest.read_text()) or {}).get("sources", {})
    return {name: float(s["fps_override"]) for name, s in sources.items()
            if s and s.get("fps_override") is not None}


def corpus_run(files: list[Path], root: Path, overrides: dict[str, float]) -> dict:
    """Parse + FK of every file once; totals of frames and seconds, per-file figures, failures."""
    frames = 0
    t_parse = t_fk = 0.0
    failures: list[str] = []
    per_file: dict[Path, tuple[int, float]] = {}
    gc.collect()
    for path in files:
        fps = overrides.get(path.relative_to(root).parts[0])
        try:
            motion, tp = common.timed(lambda: wb.load_motion(path, fps=fps), collect=False)  # noqa: B023 - called within this iteration
            _, tf = common.timed(motion.global_positions, collect=False)
        except Exception as exc:   # a benchmark reports the failure and goes on
            failures.append(f"{path.relative_to(root)}: {exc}")
            continue
        frames += motion.n_frames
        t_parse += tp
        t_fk += tf
        per_file[path] = (motion.n_frames, tp + tf)
    return {"frames": frames, "parse": t_parse, "fk": t_fk, "total": t_parse + t_fk,
            "failures": failures, "per_file": per_file}


def other_corpus_run(case_class: type[Case], files: list[Path]) -> dict:
    """Parse + FK of every BVH file once with another library, each failure caught and counted.

    Returns frames, seconds (parse + FK), the files it read, and the failures.
    """
    frames = 0
    seconds = 0.0
    read: list[Path] = []
    failures: list[str] = []
    gc.collect()
    for path in files:
        case = case_class(path)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                parsed, tp = common.timed(case.parse, collect=False)
                positions, tf = common.timed(lambda: case.fk(parsed), collect=False)  # noqa: B023 - called within this iteration
        except Exception as exc:   # noqa: BLE001 - their failures are a figure, not an error
            failures.append(f"{path.name}: {type(exc).__name__}: {str(exc)[:80]}")
            continue
        frames += int(np.shape(positions)[0])
        seconds += tp + tf
        read.append(path)
    return {"frames": frames, "seconds": seconds, "read": read, "failures": failures}


# ----------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> dict:
    parser = common.base_parser(__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=28_000,
                        help="approximate frame count of the repeated file (default 28000)")
    parser.add_argument("--corpus-runs", type=int, default=3,
                        help="passes over ../shared/mocap; the median total is reported, 0 skips it")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.frames < 1 or args.corpus_runs < 0:
        parser.error("--runs and --frames must be >= 1, --corpus-runs >= 0")
    mocap = common.mocap_root()
    source = mocap / SOURCE_FILE
    if not source.exists():
        parser.error(f"{source} not found: the shared mocap data must sit beside the repository")

    with tempfile.TemporaryDirectory(prefix="bench_io_") as tmp:
        path, n_frames = build_repeated_bvh(source, args.frames, Path(tmp))
        cases = [WorkbenchCase(path), PybvhCase(path), PymotionCase(path)]
        for case in cases:
            case.warm_up(source)
        times = common.interleaved({c.name: c.run for c in cases}, args.runs, progress=not args.json)
    n_joints = cases[0].positions.shape[1]

    med = {c.name: {phase: common.median(ts) for phase, ts in times[c.name].items()} for c in cases}
    fps = {c.name: {phase: common.rate(n_frames, s) for phase, s in med[c.name].items()} for c in cases}
    both = {c.name: common.rate(n_frames, med[c.name]["parse"] + med[c.name]["fk"]) for c in cases}
    diffs = {c.name: max_difference(c, cases[0]) for c in cases}

    print()
    common.print_table(
        ["library", "parse s", "parse frames/s", "FK s", "FK frames/s", "parse+FK frames/s",
         "max |pos - workbench|"],
        [[c.name, med[c.name]["parse"], fps[c.name]["parse"], med[c.name]["fk"], fps[c.name]["fk"],
          both[c.name], diffs[c.name] if c is not cases[0] else "-"] for c in cases],
        title=(f"{SOURCE_FILE.name} repeated to {n_frames:,} frames x {n_joints} joints: "
               f"median of {args.runs} interleaved runs (wall clock; positions in file units)"))

    wb_name = cases[0].name
    ratio_rows = []
    ratios = {}
    for other, key in ((cases[1], "pybvh"), (cases[2], "pymotion")):
        rp = common.ratio(fps[wb_name]["parse"], fps[other.name]["parse"])
        rf = common.ratio(fps[wb_name]["fk"], fps[other.name]["fk"])
        ratios[key] = (rp, rf)
        ratio_rows.append([f"workbench / {other.name}", f"{rp:.2f}x", f"{rf:.2f}x",
                           f"{common.ratio(both[wb_name], both[other.name]):.2f}x"])
    print()
    common.print_table(["frames/s ratio", "parse", "FK", "parse+FK"], ratio_rows)
    parse_ok = ratios["pybvh"][0] >= PARSE_TARGET
    fk_ok = ratios["pybvh"][1] >= FK_TARGET
    print(f"targets vs pybvh: parse >= {PARSE_TARGET}x {'met' if parse_ok else 'NOT met'}, "
          f"FK >= {FK_TARGET}x {'met' if fk_ok else 'NOT met'}")

    figures = {
        "frames": n_frames, "joints": n_joints, "runs": args.runs,
        "parse_fps": fps[wb_name]["parse"], "fk_fps": fps[wb_name]["fk"],
        "pybvh_parse_fps": fps[cases[1].name]["parse"], "pybvh_fk_fps": fps[cases[1].name]["fk"],
        "pymotion_parse_fps": fps[cases[2].name]["parse"], "pymotion_fk_fps": fps[cases[2].name]["fk"],
        "parse_ratio_vs_pybvh": ratios["pybvh"][0], "fk_ratio_vs_pybvh": ratios["pybvh"][1],
        "parse_ratio_vs_pymotion": ratios["pymotion"][0], "fk_ratio_vs_pymotion": ratios["pymotion"][1],
        "max_diff_pybvh": diffs[cases[1].name], "max_diff_pymotion": diffs[cases[2].name],
        "parse_target_met": parse_ok, "fk_target_met": fk_ok,
    }

    if args.corpus_runs > 0:
        files, note = corpus_files(mocap)
        overrides = fps_overrides(common.REPO_ROOT)
        # Each corpus pass is paired with one workbench run on the big file just before it,
        # so a burst of load from elsewhere (2 shared cores) hits both sides of the ratio.
        passes = []
        with tempfile.TemporaryDirectory(prefix="bench_io_") as tmp:
            big_case = WorkbenchCase(build_repeated_bvh(source, args.frames, Path(tmp))[0])
            for _ in range(args.corpus_runs):
                big = big_case.run()
                one = corpus_run(files, mocap, overrides)
                one["big_fps"] = common.rate(n_frames, big["parse"] + big["fk"])
                one["ratio"] = common.ratio(common.rate(one["frames"], one["total"]), one["big_fps"])
                passes.append(one)
        paired_ratio = common.median(p["ratio"] for p in passes)
        paired_big_fps = common.median(p["big_fps"] for p in passes)
        passes.sort(key=lambda p: p["total"])
        corpus = passes[len(passes) // 2]
        n_bvh = sum(1 for f in files if f.suffix.lower() == ".bvh")
        loaded = len(files) - len(corpus["failures"])
        print()
        common.print_table(
            ["corpus", "files", "frames", "parse s", "FK s", "total s", "parse+FK frames/s"],
            [[f"{mocap.name} ({n_bvh} BVH + {len(files) - n_bvh} AMC)", loaded, corpus["frames"],
              corpus["parse"], corpus["fk"], corpus["total"],
              common.rate(corpus["frames"], corpus["total"])]],
            title=f"whole corpus, workbench, one file at a time "
                  f"({'median of ' + str(args.corpus_runs) + ' passes' if args.corpus_runs > 1 else 'one pass'})")
        if note:
            print(f"note: {note}")
        for failure in corpus["failures"][:5]:
            print(f"FAILED {failure}")
        if len(corpus["failures"]) > 5:
            print(f"... and {len(corpus['failures']) - 5} more failures")
        corpus_fps = common.rate(corpus["frames"], corpus["total"])
        corpus_ratio = common.ratio(corpus_fps, both[wb_name])
        print(f"corpus frames/s / big-file parse+FK frames/s of the table above: "
              f"{common.fmt_num(corpus_fps)} / {common.fmt_num(both[wb_name])} = {corpus_ratio:.2f}")
        corpus_ratio = paired_ratio
        print(f"corpus_ratio (median over passes of corpus frames/s / big-file parse+FK frames/s "
              f"run just before it; big file median {common.fmt_num(paired_big_fps)} frames/s): "
              f"{corpus_ratio:.2f}")
        figures.update({
            "corpus_fps": corpus_fps,
            "corpus_files": loaded, "corpus_frames": corpus["frames"],
            "corpus_seconds": corpus["total"], "corpus_failures": len(corpus["failures"]),
            "corpus_amc_skipped": note is not None,
            "corpus_ratio": corpus_ratio,
            "corpus_big_file_fps": paired_big_fps,
            "corpus_ratio_vs_table": common.ratio(corpus_fps, both[wb_name]),
        })

        # The other libraries on the BVH files they can read (one pass each: they are slow),
        # against workbench's median pass on exactly those files.
        bvh_files = [f for f in files if f.suffix.lower() == ".bvh"]
        rows = []
        for case_class, key in ((PybvhCase, "pybvh"), (PymotionCase, "pymotion")):
            other = other_corpus_run(case_class, bvh_files)
            mine = [corpus["per_file"][f] for f in other["read"] if f in corpus["per_file"]]
            wb_fps = common.rate(sum(n for n, _ in mine), sum(t for _, t in mine))
            other_fps = common.rate(other["frames"], other["seconds"])
            rows.append([case_class.name, len(other["read"]), len(other["failures"]), other["frames"],
                         other_fps, wb_fps, f"{common.ratio(wb_fps, other_fps):.2f}x"])
            figures.update({f"corpus_{key}_files": len(other["read"]),
                            f"corpus_{key}_failures": len(other["failures"]),
                            f"corpus_{key}_fps": other_fps, f"corpus_workbench_fps_on_{key}_files": wb_fps,
                            f"corpus_ratio_vs_{key}": common.ratio(wb_fps, other_fps)})
            if other["failures"] and not args.json:
                print(f"  {case_class.name}: first failure {other['failures'][0]}")
        print()
        common.print_table(
            ["library", "BVH files read", "failed", "frames", "parse+FK frames/s",
             "workbench frames/s (same files)", "workbench / library"], rows,
            title="corpus BVH files each other library can read (one pass; workbench from its median pass)")
    else:
        figures["corpus_fps"] = None
        figures["corpus_ratio"] = None

    if args.json:
        common.emit_json(figures)
    return figures


if __name__ == "__main__":
    main()
