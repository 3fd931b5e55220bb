"""Write notebooks/04_assembly.ipynb (run: python notebooks/src/make_04_assembly.py)."""
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

cells = [
    new_markdown_cell("# 04 · Partial-figure assembly\n\nThe thesis's second phase (section 3.2): from hits of "
                      "one query, the partial figure of a *donor* replaces that of a *base*, after segment "
                      "alignment (Bezier interpolation of joint angles per segment) and the statistical "
                      "adjustment of the critical joint, `S = (R - M_R) / σ_R · σ_Q + M_Q` per axis. By default the "
                      "formula runs on rotation-vector components about each motion's mean rotation "
                      "(`adjust_space='rotvec'`: no gimbal lock, no wrap); `adjust_space='euler'` is the thesis's "
                      "per Euler axis, `'euler_auto'` per axis of the order farthest from gimbal lock."),
    new_code_cell("%matplotlib inline\nimport numpy as np, pandas as pd\nimport workbench as wb\nfrom workbench.notebook import notebook_database\n"
                  "from workbench.ops.batch import AssemblyBatch\nfrom workbench.ops.align import align_motion\n"
                  "from workbench.retrieval.query import infer_body_map\n"
                  "from workbench.eval.naturalness import assembly_naturalness\n"
                  "from workbench.viz.assembly_plots import plot_critical_joint, plot_direct_vs_adjusted\n"
                  "from IPython.display import display\n\ndb = notebook_database()"),
    new_markdown_cell("## Hits of the punch and walk example queries"),
    new_code_cell('punch_q = db.query_from_clip("bandai_ds1/dataset-1_punch_normal_002", "arms", 40, 120)\n'
                  'walk_q = db.query_from_clip("bandai_ds1/dataset-1_walk_normal_001", "legs", 3, 51)\n'
                  'punch_hits = db.search(punch_q, exclude_clip=True)\nwalk_hits = db.search(walk_q, exclude_clip=True)\n'
                  'print(len(punch_hits), "punch hits,", len(walk_hits), "walk hits")\n'
                  'punch = AssemblyBatch(db, punch_hits[punch_hits["source"] == "bandai_ds1"], "arms", query=punch_q)\n'
                  'walk = AssemblyBatch(db, walk_hits[walk_hits["source"] == "bandai_ds1"].head(12), "legs", pairs=6, seed=0, query=walk_q)\n'
                  'punch.table.head()'),
    new_markdown_cell("## Fig. 20: the critical joint (right shoulder) of base, aligned donor and result"),
    new_code_cell("i = 0\ncorr = punch.correspondence(i)\nprint(corr.note() or 'nothing trimmed')\n"
                  "bp = punch.parts(punch.table['base_clip'][i]); dp = punch.parts(punch.table['donor_clip'][i])\n"
                  "result = punch[i]\nbase = bp.motion.slice(int(corr.base_knots[0]), int(corr.base_knots[-1]) + 1)\n"
                  "donor = align_motion(dp.motion, corr.time_map(), bp.motion.fps)\n"
                  "figure_joints, critical = punch.joints(bp)\n"
                  "plot_critical_joint(base, donor, result, int(critical[-1]), corr.borders)"),
    new_markdown_cell("## Fig. 24: assembled directly vs with statistical adjustment\n\nAs frame strips, then "
                      "side by side in 3D (one slider for both)."),
    new_code_cell("direct = AssemblyBatch(db, punch.hits, 'arms', adjust=False, query=punch_q)[i]\n"
                  "plot_direct_vs_adjusted(direct, result, infer_body_map(result))"),
    new_code_cell("fig24 = wb.play(direct, result, labels=['assembled directly', 'with statistical adjustment'])\nfig24"),
    new_markdown_cell("## Naturalness of results against their sources\n\nOne row per motion (the result and "
                      "its two sources) by `assembly_naturalness`; `source_step_deg` is the largest frame-to-frame "
                      "rotation of the figure's and critical joints in the sources (the base; the donor at its own "
                      "rate and as it plays in the result), `border_jump_excess_deg` how far the result's largest "
                      "step at a segment border exceeds it (> 0: a jump the sources do not have)."),
    new_code_cell("tables = []\nfor name, batch in (('punch', punch), ('walk', walk)):\n"
                  "    for k in range(min(len(batch), 6)):\n"
                  "        b = batch.parts(batch.table['base_clip'][k]); d = batch.parts(batch.table['donor_clip'][k])\n"
                  "        joints, critical = batch.joints(b)\n"
                  "        t = assembly_naturalness(batch[k], b.motion, d.motion, batch.correspondence(k),\n"
                  "                                 np.union1d(joints, critical), method=batch.method)\n"
                  "        tables.append(t.assign(query=name, assembly=k))\n"
                  "metrics = pd.concat(tables, ignore_index=True)\n"
                  "columns = ['foot_skate_m_s', 'penetration_m', 'jerk_m_s3', 'max_step_deg', 'border_jump_deg', "
                  "'source_step_deg', 'border_jump_excess_deg']\n"
                  "summary = metrics.groupby(['query', 'motion'])[columns].median().round(3)\n"
                  "result_rows = metrics[metrics['motion'] == 'result']\n"
                  "print('border jumps above the sources\\' largest step:', int((result_rows['border_jump_excess_deg'] > 1e-6).sum()), "
                  "'of', len(result_rows))\nsummary"),
    new_markdown_cell("## Base, donor and result side by side"),
    new_code_cell("player = wb.play(base, donor, result, labels=['base', 'aligned donor', 'result'])\nplayer"),
    new_markdown_cell("## Export one result as BVH (reads in Blender / MotionBuilder)"),
    new_code_cell("import tempfile, pathlib\nout = pathlib.Path(tempfile.mkdtemp()) / 'punch_assembly.bvh'\n"
                  "wb.save_bvh(result, out)\nback = wb.load_motion(out)\n"
                  "print(out.name, back, 'max position difference', float(np.abs(back.global_positions() - result.global_positions()).max()))"),
]
nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
path = Path(__file__).resolve().parents[1] / "04_assembly.ipynb"
nbformat.write(nb, path)
print(path)
