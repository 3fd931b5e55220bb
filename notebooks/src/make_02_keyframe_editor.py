"""Write notebooks/02_keyframe_editor.ipynb (run: python notebooks/src/make_02_keyframe_editor.py)."""
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

cells = [
    new_markdown_cell(
        "# 02 · The key-frame editor: make a query, see its features, search\n\n"
        "The thesis's animation generator (section 3, Figs. 11 and 12): key frames at frame numbers, each a "
        "pose (joint rotations and root position), interpolated to a motion. `wb.editor(db, ...)` adds what the "
        "thesis's generator lacks: the chosen feature set's quantities and thresholds for the current frame, "
        "the segment sequence of the whole motion (the query that would be sent), and a Search button.\n\n"
        "Here the editor is driven from code (every control is a method: `add_key`, `select_joint`, "
        "`set_angle`, `set_pose_from`, `undo`, `search`, ...); the last cell shows it to use by hand."),
    new_code_cell(
        "import workbench as wb\nfrom workbench.notebook import notebook_database\n"
        "from workbench.ops.keyframes import KeyframeSequence\nfrom IPython.display import display\n\n"
        "db = notebook_database()\n"
        "PUNCH = 'bandai_ds1/dataset-1_punch_normal_002'\nWALK = 'bandai_ds1/dataset-1_walk_normal_001'"),
    new_markdown_cell(
        "## The punch query (Fig. 21): five key poses\n\n"
        "On the Bandai rig, starting from a standing pose: a key every few frames, each pose copied from a "
        "frame of a punching take (arm bent, extended, bent, extended, bent)."),
    new_code_cell(
        "punch_clip = db.motion(PUNCH)\n"
        "punch = wb.editor(db, KeyframeSequence.standing(db, PUNCH, n_frames=90), 'arms', exclude_clip=PUNCH)\n"
        "for key, clip_frame in [(0, 40), (14, 54), (30, 70), (66, 106), (85, 125)]:\n"
        "    if key:\n        punch.add_key(key)\n"
        "    punch.set_pose_from(punch_clip, clip_frame)\n"
        "print('keys at frames', punch.sequence.key_frames.tolist(), '-', punch.motion)\n"
        "punch.feature_table(14)"),
    new_markdown_cell(
        "### Editing a joint by its role, live features\n\n"
        "Select the key at frame 30 and the right elbow (by canonical role: the same call works on every rig), "
        "bend it further and straighten it: the readout of F3 follows; `undo` takes the whole edit back."),
    new_code_cell(
        "punch.select_key(30)\npunch.select_joint('right elbow')\n"
        "print('right elbow =', punch.joint_name, 'angles', punch.joint_angles().round(1))\n"
        "before = punch.feature_table(30)\n"
        "angles = punch.joint_angles()\n"
        "for delta in (10, 20, 30, 40, 50, 60):           # one drag of the third slider\n"
        "    punch.set_angle(2, angles[2] + delta)\n"
        "after = punch.feature_table(30)\n"
        "print('F3 at frame 30:', before.loc['F3', 'shown'], '->', after.loc['F3', 'shown'], '|', after.loc['F3', 'rule'])\n"
        "punch.undo()\nprint('after undo:', punch.feature_table(30).loc['F3', 'shown'])"),
    new_markdown_cell("### The query the punch would send: its segments"),
    new_code_cell("print(punch.query)\npunch.query.segments"),
    new_markdown_cell("### Search (arms)"),
    new_code_cell(
        "punch_hits = punch.search()\nprint(len(punch_hits), 'punch hits')\n"
        "wb.counts_by_class(punch_hits)"),
    new_markdown_cell(
        "## The walk query (Fig. 22): four key poses\n\n"
        "The same on a walking take, searched with the legs."),
    new_code_cell(
        "walk_clip = db.motion(WALK)\n"
        "walk = wb.editor(db, KeyframeSequence.standing(db, WALK, n_frames=49), 'legs', exclude_clip=WALK)\n"
        "for key, clip_frame in [(0, 3), (16, 19), (32, 35), (48, 51)]:\n"
        "    if key:\n        walk.add_key(key)\n"
        "    walk.set_pose_from(walk_clip, clip_frame)\n"
        "print(walk.query)\ndisplay(walk.feature_table(16))\nwalk.query.segments"),
    new_code_cell(
        "walk_hits = walk.search()\nprint(len(walk_hits), 'walk hits')\n"
        "wb.counts_by_class(walk_hits)"),
    new_markdown_cell(
        "## The shipped example queries\n\n"
        "`wb.example_queries()`: the thesis's punch (Fig. 21, five key poses) and walk (Fig. 22, four key poses), "
        "authored by role on a standard skeleton; opened in the editor and searched the same way."),
    new_code_cell(
        "for name, feature_set in (('punch', 'arms'), ('walk', 'legs')):\n"
        "    shipped = wb.editor(db, name, feature_set)\n"
        "    hits = shipped.search()\n"
        "    print(f'shipped {name}: {len(shipped.query)} segments, {len(hits)} hits')\n"
        "    display(wb.counts_by_class(hits).head(6))"),
    new_markdown_cell("## A hit beside the query\n\nThe first walk hit, played beside the edited walk."),
    new_code_cell("walk.play_hit(0)"),
    new_markdown_cell(
        "## The editor\n\n"
        "Move a slider: the figure, the feature readout and the query's segments follow. Play runs the "
        "interpolated motion; Search lists the hits; choose a row to play that hit beside the query."),
    new_code_cell("punch.select_key(14)\npunch.select_joint('right elbow')\npunch"),
]
nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
path = Path(__file__).resolve().parents[1] / "02_keyframe_editor.ipynb"
nbformat.write(nb, path)
print(path)
