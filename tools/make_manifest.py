#!/usr/bin/env python3
"""Generate ``data_manifest.yaml`` from the shared mocap mirror and its ``clips.csv``.

Usage (from the repository root)::

    .venv/bin/python tools/make_manifest.py --mocap ../shared/mocap --out data_manifest.yaml

For every motion file (BVH, AMC), ASF skeleton and licence file of every source the manifest
records its public source URL (``raw.githubusercontent.com`` at the pinned commit), sha256,
size in bytes, licence and labels. Per source it records the body model the features need:
licence files, skeleton family, up axis, unit scale to metres, frame-rate override, rest-pose
fix and the canonical-role -> joint-name map.

The per-source decisions live in :data:`SOURCES` below, each with the evidence behind it (it
is copied into the YAML as comments). The numeric evidence for the unit (thigh and shin
lengths from the rest OFFSETs / ASF bone lengths) is recomputed from the files on every run
and the run fails if a file's thigh or shin would come out outside 0.30-0.55 m, or a role
names a joint that some file of the source lacks. The output is deterministic: sources and
files sorted by name, fixed key order, no timestamps.
"""
from __future__ import annotations

import argparse
import csv
import fnmatch
import hashlib
import statistics
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MOCAP = REPO_ROOT.parent / "shared" / "mocap"
DEFAULT_OUT = REPO_ROOT / "data_manifest.yaml"
COMMAND = "python tools/make_manifest.py --mocap ../shared/mocap --out data_manifest.yaml"
MANIFEST_VERSION = 1

# The canonical order of workbench.core.roles.ROLES; repeated here so the tool runs without the
# package installed. tests/test_manifest.py checks the two agree.
ROLES = ("root", "spine", "chest", "neck", "head",
         "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist",
         "l_hip", "l_knee", "l_ankle", "l_toes", "r_hip", "r_knee", "r_ankle", "r_toes")

CMU_ASF_UNIT = 0.0254 / 0.45
"""Metres per CMU ASF length unit: ``:units length 0.45`` means lengths are inches x 0.45."""

LABEL_FIELDS = ("action_class", "content", "style", "side", "subject")
LICENCE_NOTE = "licence/notice file; no verified public URL for these bytes, fetched only from a mirror"
UNIT_CANDIDATES = (("m", 1.0), ("cm", 0.01), ("inch", 0.0254), ("CMU ASF unit", CMU_ASF_UNIT))


def _lr(left: str, right: str, **shared: str) -> dict[str, str | None]:
    """Role map from the left-side names; ``right`` replaces ``left`` in them."""
    out: dict[str, str | None] = dict(shared)
    for role in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "toes"):
        key = f"l_{role}"
        if key in shared:
            name = shared[key]
            out[key] = name
            out[f"r_{role}"] = None if name is None else name.replace(left, right)
    return {role: out[role] for role in ROLES}


@dataclass(frozen=True)
class SourceDecision:
    """What the generator writes for one source, with the reasoning shown as comments."""

    title: str
    licence_files: tuple[str, ...]
    licence_summary: str
    skeleton: str
    up_axis: str
    up_axis_why: str
    unit: float
    unit_name: str
    fps_override: float | None
    fps_why: str
    rest_fix: dict[str, Any] | None
    rest_fix_why: str
    roles: dict[str, str | None]
    roles_why: str
    unit_overrides: tuple[tuple[str, float, str], ...] = ()  # (file-name glob, unit, name)


CMU_ACK = ("Acknowledge: \"The data used in this project was obtained from mocap.cs.cmu.edu. "
           "The database was created with funding from NSF EIA-0196217.\"")

SOURCES: dict[str, SourceDecision] = {
    "bandai_ds1": SourceDecision(
        title="Bandai Namco Research Motion dataset 1: walks in 15 styles, runs, punches, kick, gestures",
        licence_files=("LICENSE.txt", "README.md"),
        licence_summary=(
            "CC BY-NC 4.0 (Creative Commons Attribution-NonCommercial 4.0 International): "
            "you may share and adapt with attribution, for non-commercial purposes only. "
            "(c) 2022 Bandai Namco Research Inc. Credit: Bandai-Namco-Research-Motiondataset-1, "
            "Bandai Namco Research Inc. README.md carries the copyright notice."),
        skeleton="bandai_22",
        up_axis="y",
        up_axis_why=("Hips carries the translation; its Yposition is ~90 cm in walking frames and "
                     "forward kinematics gives a ~137 cm vertical extent in Y (X/Z extents are "
                     "the walk path). joint_Root stays at the origin on the floor."),
        unit=0.01, unit_name="cm",
        fps_override=None,
        fps_why="Frame Time 0.0333333 in every file = 30 fps, as the dataset README states.",
        rest_fix=None,
        rest_fix_why=("null: the rest pose is not a standing pose, every bone lies along its "
                      "own local +-X axis (e.g. Spine OFFSET 15.7 0 0, LowerLeg_L 39.1 0 0), so "
                      "no single root rotation fixes it; the animated Hips rotation (about 86 deg "
                      "about Z) stands the figure up in Y and forward kinematics is already Y-up. "
                      "Native rotations are only comparable between clips of this skeleton."),
        roles=_lr("_L", "_R", root="Hips", spine="Spine", chest="Chest", neck="Neck", head="Head",
                  l_shoulder="UpperArm_L", l_elbow="LowerArm_L", l_wrist="Hand_L",
                  l_hip="UpperLeg_L", l_knee="LowerLeg_L", l_ankle="Foot_L", l_toes="Toes_L"),
        roles_why=("root is Hips (the pelvis; joint_Root is a floor anchor at 0 0 0). Shoulder_L "
                   "is the clavicle, UpperArm_L starts at the humerus head. Left/right checked "
                   "with forward kinematics of walk_normal_001, walk-back_normal_001, "
                   "kick_normal_001: with forward := (UpperLeg_L - UpperLeg_R) x up, the toes "
                   "point forward (cos 0.94, 0.99, 0.83), the walk moves +803 cm forward and "
                   "walk-back -123 cm, so *_L is the subject's left side (right-handed frame)."),
    ),
    "cmu_style_walks": SourceDecision(
        title="CMU walk loops in many styles (subjects 120, 137, 142; style labels unverified)",
        licence_files=("LICENSE-cmu_style_walks_atk.txt",),
        licence_summary=(
            "CMU Graphics Lab Motion Capture Database: free for research and commercial use. "
            + CMU_ACK + " Loops edited in trangdang168/animation-toolkit (code MIT, Packt 2017). "
            "Style labels come from the CMU index by take number and are unverified."),
        skeleton="cmu_bvh_29",
        up_axis="y",
        up_axis_why=("spine OFFSETs stack along +Y (upperback, thorax, lowerneck ~12 each), legs "
                     "along -Y; forward kinematics gives a ~141 cm vertical extent in Y."),
        unit=0.01, unit_name="cm",
        fps_override=None,
        fps_why="Frame Time 0.00833333 in every file = 120 fps, the CMU capture rate.",
        rest_fix=None,
        rest_fix_why="null: the rest pose already stands Y-up (spine +Y, legs and arms -Y).",
        roles=_lr("l", "r", root="root", spine="upperback", chest="thorax", neck="lowerneck",
                  head="head", l_shoulder="lhumerus", l_elbow="lradius", l_wrist="lwrist",
                  l_hip="lfemur", l_knee="ltibia", l_ankle="lfoot", l_toes="ltoes"),
        roles_why=("ASF-derived skeleton: a joint sits at the start of the bone it is named after "
                   "(lhumerus at the shoulder, lradius at the elbow, lwrist at the wrist, lfemur "
                   "at the hip, ltibia at the knee, lfoot at the ankle, ltoes at the ball). "
                   "lowerback has OFFSET 0 (it is the root), so spine = upperback (12 cm up) and "
                   "chest = thorax (25 cm up); neck = lowerneck (base of the neck), head = head. "
                   "Left/right: lfemur OFFSET +9.1 X, rfemur -8.5 X, lhumerus +20.6 X; forward "
                   "kinematics of 120_05 and 142_01: toes point along (lfemur - rfemur) x up "
                   "(cos 0.98, 0.99) and the loops walk that way (+91, +61 cm), so l* is left."),
    ),
    "cmu_bfa_m21": SourceDecision(
        title="CMU content clips (boxing, walk, jumps, kick) and BFA style walks on one 21-joint skeleton",
        licence_files=("LICENSE-m21_semi_style.txt",),
        licence_summary=(
            "Repository zzzark/Semi-Motion-Style-Transfer: code MIT (c) 2023 Ruikun Zheng. "
            "content_* clips come from the CMU database (free for research and commercial use; "
            + CMU_ACK[len("Acknowledge: "):] + "); style_* clips come from the BFA dataset "
            "(Aberman et al. 2020, SIGGRAPH), research use."),
        skeleton="m21",
        up_axis="y",
        up_axis_why=("Hips Yposition ~90 (content) / ~17.5 (style) while standing, spine OFFSETs "
                     "along +Y; forward kinematics gives the body's vertical extent in Y."),
        unit=0.01, unit_name="cm",
        unit_overrides=(("style_*.bvh", CMU_ASF_UNIT, "CMU ASF units (inch x 0.45)"),),
        fps_override=None,
        fps_why=("Frame Time 0.016667 in every file = 60 fps; the content walk's cadence at 60 fps "
                 "(1.4-1.5 steps/s at ~0.95 m/s) is plausible."),
        rest_fix=None,
        rest_fix_why="null: the rest pose is a Y-up T-pose (legs -Y, arms +-X).",
        roles=_lr("Left", "Right", root="Hips", spine="Spine", chest="Spine1", neck="Neck1",
                  head="Head", l_shoulder="LeftArm", l_elbow="LeftForeArm", l_wrist="LeftHand",
                  l_hip="LeftUpLeg", l_knee="LeftLeg", l_ankle="LeftFoot", l_toes="LeftToeBase"),
        roles_why=("LeftShoulder (OFFSET 0 0 0) is the clavicle, LeftArm the humerus head. "
                   "Left/right: LeftUpLeg OFFSET +9.2 X, LeftArm +19.9 X, LeftToeBase +11.9 Z "
                   "(forward); forward kinematics of content_walk, content_kick, content_box-1: "
                   "toes point along (LeftUpLeg - RightUpLeg) x up (cos 0.99, 0.99, 0.96) and "
                   "the walk moves that way (+265 cm), so Left* is left. The style_* files use "
                   "the same joint names with ~1/5.9 the lengths (see the unit comment)."),
    ),
    "hachaj_karate": SourceDecision(
        title="Shorin-ryu karate kicks, blocks and elbow strikes, left/right, 3 sessions (T. Hachaj)",
        licence_files=("LICENSE-hachaj_karate.txt",),
        licence_summary=(
            "No licence stated: the repository browarsoftware/MoCapEigen has no LICENSE and no "
            "README. Treat as research-only data; cite T. Hachaj (MoCapEigen) and contact the "
            "author (github.com/browarsoftware) before redistributing."),
        skeleton="shadow_20",
        up_axis="y",
        up_axis_why=("CAREFUL: the *rest* skeleton is Z-up (legs -Z, spine +Z), but the animated "
                     "data is Y-up: the root Yposition is a constant ~93 cm (sr1), 90 (sr2), 102 "
                     "(sr3) and the root's innermost Xrotation is about -90 deg in every frame "
                     "(e.g. mean -88.9 in sr1_age_uke_left_00), which turns the Z-up skeleton Y-up. "
                     "Forward kinematics gives a ~143 cm vertical extent in Y, feet at Y ~7 cm. "
                     "So positions from the file are Y-up: do NOT convert Z-up to Y-up on top."),
        unit=0.01, unit_name="cm",
        fps_override=100.0,
        fps_why=("340 of 360 files say Frame Time 0.0 and the 20 others 0.01; clips.csv notes "
                 "100 fps. At 100 fps the front kicks (mae geri) reach peak foot speeds of "
                 "6-12 m/s (at 30 fps they would be 2-4 m/s, too slow for a kick)."),
        rest_fix={"euler_order": "XYZ", "angles_deg": [-90.0, 0.0, 0.0]},
        rest_fix_why=("Q = rotation -90 deg about X maps the Z-up rest skeleton to Y-up (+Z -> +Y, "
                      "the implied facing -Y -> +Z as in the other sources). Apply it as a change "
                      "of rest frame: OFFSETs (and End Sites) o' = Q o, root local rotation "
                      "R' = R Q^-1, every other joint R' = Q R Q^-1 (global rotations G' = G Q^-1). "
                      "Global positions are unchanged (checked: max difference 7e-14 cm on "
                      "sr2_mae_geri_left_00), the rest pose then stands Y-up (Head +56.9 Y, "
                      "feet -87.6 Y, LeftThigh +8.4 X) and the root rotation keeps only heading "
                      "and a pelvis tilt (median 8.5 deg) instead of the constant -90 deg. "
                      "Needed only where native rotations are compared or transferred "
                      "(assembly, angle plots); canonical positions do not need it. Note: the "
                      "root has no translation at all (stepping kicks stay in place), and the "
                      "rest arms are asymmetric (left forearm +Z, right forearm -Z)."),
        roles=_lr("Left", "Right", root="Hips", spine="SpineMid", chest="Chest", neck="Neck",
                  head="Head", l_shoulder="LeftArm", l_elbow="LeftForearm", l_wrist="LeftHand",
                  l_hip="LeftThigh", l_knee="LeftLeg", l_ankle="LeftFoot", l_toes=None),
        roles_why=("No toe joints (leaf joints without End Site): l_toes/r_toes are null. "
                   "spine = SpineMid (17.6 cm above Hips, like the others' spine joints at "
                   "12-16 cm; SpineLow is only 4.7 cm above the root). LeftShoulder is the "
                   "clavicle, LeftArm the humerus head (16.7 cm lateral). Left/right: LeftThigh "
                   "OFFSET +8.4 X in the rest frame; forward kinematics of mae_geri_left/right "
                   "(sr1, sr2, sr3): the named kicking ankle (LeftFoot in *_left) reaches 65-84 "
                   "cm in front of the root along (LeftThigh - RightThigh) x up, so the kick goes "
                   "forward and Left* is the subject's left; the file labels agree."),
    ),
    "cmu_asfamc": SourceDecision(
        title="CMU ASF/AMC: walk 07_05, run 09_06, karate kata 135_06",
        licence_files=("LICENSE-cmu_asfamc_usc.txt",),
        licence_summary=(
            "CMU Graphics Lab Motion Capture Database: free for research and commercial use. "
            + CMU_ACK + " The repository (USC CSCI 520 starter data) has no LICENSE file."),
        skeleton="cmu_asf",
        up_axis="y",
        up_axis_why=("ASF root 'order TX TY TZ', bone directions: femur/tibia -Y, spine +Y; "
                     "AMC root TY ~16 units (0.90 m) while walking."),
        unit=CMU_ASF_UNIT, unit_name="CMU ASF units (inch x 0.45)",
        fps_override=120.0,
        fps_why="AMC files carry no frame rate; CMU captured at 120 fps (see the licence note).",
        rest_fix=None,
        rest_fix_why="null: the ASF rest pose is a Y-up T-pose (bone directions are global).",
        roles=_lr("l", "r", root="root", spine="upperback", chest="thorax", neck="lowerneck",
                  head="head", l_shoulder="lhumerus", l_elbow="lradius", l_wrist="lwrist",
                  l_hip="lfemur", l_knee="ltibia", l_ankle="lfoot", l_toes="ltoes"),
        roles_why=("An ASF joint is the start of the bone of that name: lfemur starts at the hip, "
                   "ltibia at the knee, lfoot at the ankle, ltoes at the ball, lhumerus at the "
                   "shoulder, lradius at the elbow, lwrist at the wrist. Left/right: lfemur "
                   "direction +0.34 X, lhumerus +1 X, lfoot direction +0.97 Z (forward), and "
                   "+X = up (+Y) x forward (+Z), so l* is the subject's left."),
    ),
}


# --------------------------------------------------------------------------------- parsing

@dataclass(frozen=True)
class SkeletonHeader:
    """Joint names with their rest offset lengths, enough for role and unit checks."""

    names: tuple[str, ...]
    offset_length: dict[str, float]  # joint -> |OFFSET| (BVH) or bone length (ASF)


def read_bvh_header(path: Path) -> SkeletonHeader:
    """Joint names (ROOT/JOINT lines) and the length of each joint's OFFSET."""
    names: list[str] = []
    lengths: dict[str, float] = {}
    pending: str | None = None  # joint whose OFFSET comes next (None inside End Site)
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            tokens = line.split()
            if not tokens:
                continue
            if tokens[0] in ("ROOT", "JOINT"):
                pending = tokens[1]
                names.append(pending)
            elif tokens[0] == "End":
                pending = None
            elif tokens[0] == "OFFSET" and pending is not None:
                lengths[pending] = sum(float(v) ** 2 for v in tokens[1:4]) ** 0.5
                pending = None
            elif tokens[0] == "MOTION":
                break
    return SkeletonHeader(tuple(names), lengths)


def read_asf_header(path: Path) -> SkeletonHeader:
    """``root`` plus the bonedata names; a bone's length is given to the joint at its end.

    The joint a bone starts at carries the bone's name, so the joint at the *end* of bone
    ``lfemur`` is ``ltibia``; this maps lengths like BVH OFFSETs (the knee joint's offset is
    the thigh length). Leaf bones' lengths are not needed and are dropped.
    """
    names = ["root"]
    bone_length: dict[str, float] = {}
    children: dict[str, list[str]] = {}
    section = ""
    current: str | None = None
    with path.open(encoding="utf-8", errors="replace") as fh:
        for line in fh:
            tokens = line.split()
            if not tokens:
                continue
            if tokens[0].startswith(":"):
                section = tokens[0]
                continue
            if section == ":bonedata":
                if tokens[0] == "name":
                    current = tokens[1]
                    names.append(current)
                elif tokens[0] == "length" and current is not None:
                    bone_length[current] = float(tokens[1])
            elif section == ":hierarchy" and tokens[0] not in ("begin", "end"):
                children.setdefault(tokens[0], []).extend(tokens[1:])
    lengths = {child: bone_length.get(parent, 0.0)
               for parent, kids in children.items() for child in kids}
    return SkeletonHeader(tuple(names), lengths)


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def raw_url(repo: str, commit: str, path: str) -> str:
    """The raw.githubusercontent.com URL of ``path`` at ``commit`` (path URL-quoted)."""
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{quote(path, safe='/')}"


# ------------------------------------------------------------------------------ generation

def _none_if_empty(value: str) -> str | None:
    value = value.strip()
    return value or None


def _unit_for(decision: SourceDecision, file_name: str) -> tuple[float, str, bool]:
    for pattern, unit, name in decision.unit_overrides:
        if fnmatch.fnmatch(file_name, pattern):
            return unit, name, True
    return decision.unit, decision.unit_name, False


def build(mocap: Path) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Collect sources and file entries; returns (manifest dict, per-source evidence lines).

    Raises:
        SystemExit: the mirror disagrees with the decisions (missing file, unknown source,
            role to a missing joint, implausible bone length); the message names the file.
    """
    csv_path = mocap / "clips.csv"
    with csv_path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise SystemExit(f"{csv_path}: no rows")

    files: list[dict[str, Any]] = []
    origin: dict[str, tuple[str, str]] = {}
    thighs: dict[str, list[tuple[float, float, str]]] = {}  # source -> (thigh m, shin m, unit)
    headers: dict[str, SkeletonHeader] = {}
    for line_no, row in enumerate(rows, start=2):
        rel, source, fmt = row["path"], row["source"], row["format"]
        where = f"{csv_path}:{line_no}: {rel}"
        if source not in SOURCES:
            raise SystemExit(f"{where}: source {source!r} has no decision in tools/make_manifest.py")
        if not rel.startswith(source + "/"):
            raise SystemExit(f"{where}: path is not under the source folder {source}/")
        full = mocap / rel
        if not full.is_file():
            raise SystemExit(f"{where}: file not found in the mirror")
        repo, commit = row["source_repo"], row["source_commit"]
        if origin.setdefault(source, (repo, commit)) != (repo, commit):
            raise SystemExit(f"{where}: repository/commit differ from the source's other files")
        decision = SOURCES[source]
        entry: dict[str, Any] = {
            "path": rel,
            "source": source,
            "format": fmt,
            "url": raw_url(repo, commit, row["source_path"]),
            "sha256": sha256_of(full),
            "size": full.stat().st_size,
            "licence": row["license"].strip(),
        }
        for label in LABEL_FIELDS:
            entry[label] = _none_if_empty(row[label])
        entry["note"] = _none_if_empty(row["note"])
        entry["asf"] = None
        entry["unit"] = None
        if fmt == "amc":
            asf = f"{source}/{full.stem.split('_')[0]}.asf"
            if not (mocap / asf).is_file():
                raise SystemExit(f"{where}: its skeleton {asf} is not in the mirror")
            entry["asf"] = asf
        if fmt in ("bvh", "asf"):
            header = read_bvh_header(full) if fmt == "bvh" else read_asf_header(full)
            headers[rel] = header
            for role, joint in decision.roles.items():
                if joint is not None and joint not in header.names:
                    raise SystemExit(f"{where}: role {role} -> joint {joint!r} is not in the file")
            unit, _, overridden = _unit_for(decision, full.name)
            if overridden:
                entry["unit"] = unit
            knee, ankle = decision.roles["l_knee"], decision.roles["l_ankle"]
            thigh = header.offset_length[knee] * unit
            shin = header.offset_length[ankle] * unit
            for what, metres in (("thigh", thigh), ("shin", shin)):
                if not 0.30 <= metres <= 0.55:
                    raise SystemExit(f"{where}: {what} would be {metres:.3f} m with unit {unit}: "
                                     "implausible, check the unit decision")
            thighs.setdefault(source, []).append((thigh / unit, shin / unit, full.name))
        files.append(entry)

    # Licence files: copied from the mirror by `workbench data fetch --from`. Most were
    # compiled by whoever assembled the mirror (a source line plus the upstream licence or a
    # note) and none could be checked against a public URL, so url is null.
    for source, decision in SOURCES.items():
        if source not in origin:
            raise SystemExit(f"{csv_path}: no files for source {source}")
        for name in decision.licence_files:
            full = mocap / source / name
            if not full.is_file():
                raise SystemExit(f"{full}: licence file not found in the mirror")
            entry = {"path": f"{source}/{name}", "source": source, "format": "licence",
                     "url": None, "sha256": sha256_of(full), "size": full.stat().st_size,
                     "licence": rows_licence(rows, source)}
            for label in LABEL_FIELDS:
                entry[label] = None
            entry.update(note=LICENCE_NOTE, asf=None, unit=None)
            files.append(entry)

    files.sort(key=lambda e: e["path"])
    evidence = {source: _unit_evidence(SOURCES[source], thighs.get(source, []))
                for source in SOURCES}
    sources: dict[str, Any] = {}
    for source in sorted(SOURCES):
        decision = SOURCES[source]
        repo, commit = origin[source]
        sources[source] = {
            "title": decision.title,
            "repository": repo,
            "commit": commit,
            "homepage": f"https://github.com/{repo}/tree/{commit}",
            "licence": rows_licence(rows, source),
            "licence_files": list(decision.licence_files),
            "licence_summary": decision.licence_summary,
            "skeleton": decision.skeleton,
            "up_axis": decision.up_axis,
            "unit": decision.unit,
            "fps_override": decision.fps_override,
            "rest_fix": decision.rest_fix,
            "roles": decision.roles,
        }
    return {"manifest_version": MANIFEST_VERSION, "sources": sources, "files": files}, evidence


def rows_licence(rows: list[dict[str, str]], source: str) -> str:
    licences = sorted({r["license"].strip() for r in rows if r["source"] == source})
    if len(licences) != 1:
        raise SystemExit(f"clips.csv: source {source} has {len(licences)} different licences")
    return licences[0]


def _unit_evidence(decision: SourceDecision, lengths: list[tuple[float, float, str]]) -> list[str]:
    """Comment lines: thigh/shin in file units and metres, per unit group."""
    lines = []
    groups: dict[tuple[float, str], list[tuple[float, float, str]]] = {}
    for thigh, shin, name in lengths:
        unit, unit_name, _ = _unit_for(decision, name)
        groups.setdefault((unit, unit_name), []).append((thigh, shin, name))
    for (unit, unit_name), items in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        th = [t for t, _, _ in items]
        sh = [s for _, s, _ in items]
        which = "files" if len(items) != 1 else "file"
        lines.append(
            f"{len(items)} {which} in {unit_name} (x {unit:.9g} m): thigh (|OFFSET| of "
            f"{decision.roles['l_knee']}) median {statistics.median(th):.2f} "
            f"[{min(th):.2f}-{max(th):.2f}] -> {statistics.median(th) * unit:.3f} m, shin "
            f"median {statistics.median(sh):.2f} -> {statistics.median(sh) * unit:.3f} m")
        median = statistics.median(th)
        others = ", ".join(f"{name} {median * scale:.3g} m" for name, scale in UNIT_CANDIDATES
                           if scale != unit)
        lines.append(f"(adult thigh ~0.40-0.45 m; the same thigh read as {others})")
    for pattern, unit, name in decision.unit_overrides:
        lines.append(f"files matching {pattern} are in {name}: their entries carry "
                     f"unit: {unit!r}, which overrides this source unit")
    return lines


# -------------------------------------------------------------------------------- emitting

def _scalar(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    text = yaml.safe_dump(value, default_flow_style=True, allow_unicode=True, width=10_000)
    text = text.strip()
    if text.endswith("\n..."):
        text = text[: -len("\n...")]
    if text.endswith("..."):
        text = text[:-3].strip()
    return text


def _comment(text: str, indent: str, width: int = 96) -> list[str]:
    return [f"{indent}# {line}" for line in textwrap.wrap(text, width - len(indent) - 2)]


def emit(manifest: dict[str, Any], evidence: dict[str, list[str]]) -> str:
    """Render the manifest as commented, deterministic YAML."""
    out = [
        "# data_manifest.yaml -- GENERATED, do not edit by hand.",
        f"# Generated by tools/make_manifest.py from ../shared/mocap/clips.csv: {COMMAND}",
        "# (run from the repository root with the project's venv python).",
        "# Per-source decisions and their evidence are in tools/make_manifest.py (SOURCES).",
        "#",
        "# sources.<name>: licence files (in the source folder), skeleton family, up axis of the",
        "#   positions forward kinematics gives, unit = metres per file unit, fps_override (wins",
        "#   over the file's Frame Time when not null), rest_fix (null, or a rotation Q to apply",
        "#   as a change of rest frame, see hachaj_karate), roles: canonical body role -> joint",
        "#   name (null = the skeleton lacks it); roles are in workbench.core.roles.ROLES order.",
        "# files: one entry per file, sorted by path (relative to the data directory); url is",
        "#   the file at the pinned commit (null for licence files compiled by the mirror),",
        "#   unit overrides the source's unit for that file when not null, asf names the",
        "#   skeleton of an AMC file.",
        f"manifest_version: {manifest['manifest_version']}",
        "sources:",
    ]
    for name, spec in manifest["sources"].items():
        decision = SOURCES[name]
        out.append(f"  {name}:")
        for key in ("title", "repository", "commit", "homepage", "licence", "licence_files"):
            out.append(f"    {key}: {_scalar(spec[key])}")
        out.append("    licence_summary: >-")
        out += [f"      {line}" for line in textwrap.wrap(spec["licence_summary"], 90)]
        out.append(f"    skeleton: {_scalar(spec['skeleton'])}")
        out += _comment(decision.up_axis_why, "    ")
        out.append(f"    up_axis: {_scalar(spec['up_axis'])}")
        for line in evidence[name]:
            out += _comment(line, "    ")
        out.append(f"    unit: {_scalar(spec['unit'])}  # {decision.unit_name}")
        out += _comment(decision.fps_why, "    ")
        out.append(f"    fps_override: {_scalar(spec['fps_override'])}")
        out += _comment(decision.rest_fix_why, "    ")
        out.append(f"    rest_fix: {_scalar(spec['rest_fix'])}")
        out += _comment(decision.roles_why, "    ")
        out.append("    roles:")
        for role in ROLES:
            out.append(f"      {role}: {_scalar(spec['roles'][role])}")
    body = yaml.safe_dump({"files": manifest["files"]}, sort_keys=False, allow_unicode=True,
                          width=10_000, default_flow_style=False)
    return "\n".join(out) + "\n" + body


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", type=Path, default=DEFAULT_MOCAP,
                        help="the mirror folder holding clips.csv (default: ../shared/mocap)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="where to write the manifest (default: data_manifest.yaml)")
    args = parser.parse_args(argv)
    manifest, evidence = build(args.mocap)
    text = emit(manifest, evidence)
    if yaml.safe_load(text) != manifest:  # the comments must not change the data
        raise SystemExit("internal error: emitted YAML does not round-trip")
    args.out.write_text(text, encoding="utf-8")
    n_motion = sum(e["format"] in ("bvh", "amc") for e in manifest["files"])
    print(f"wrote {args.out}: {len(manifest['sources'])} sources, {len(manifest['files'])} files "
          f"({n_motion} motion files)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
