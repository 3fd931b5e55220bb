"""Write notebooks/05_rater_study.ipynb (run: python notebooks/src/make_05_rater_study.py)."""
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

cells = [
    new_markdown_cell("# 05 · The rater-acceptance study\n\nThe thesis (section 4.2) judged naturalness by four "
                      "raters marking each assembly O (natural) or X. Here: Tables 3 and 4 replayed from their "
                      "counts, then a small new study on our database, rated through the session API (the same "
                      "calls the rating widget makes), its tables, the automatic rater's and Cohen's κ."),
    new_code_cell("import tempfile, pathlib\nimport workbench as wb\nfrom workbench.notebook import notebook_database\n"
                  "from workbench.eval.study import replay, sample_size_text, study_tables, kappa_table\n"
                  "from workbench.eval.rating import StudyDefinition, StudyAssemblies, RaterSession, final_marks, "
                  "rate_automatically\nfrom workbench.viz.rater import RaterWidget"),
    new_markdown_cell("## Tables 3 and 4, recomputed beside the printed values\n\n`!` marks a printed average that "
                      "is not the recomputed one rounded half up; the intervals are Wilson 95 %."),
    new_code_cell("tables = replay()\nfor t in tables:\n    print(t, end='\\n\\n')\n"
                  "print('flagged:', [q for t in tables for q in t.flagged()])\nprint(sample_size_text(tables))"),
    new_markdown_cell("## A new study: the example punch and walk queries\n\nA study's queries are by default the "
                      "shipped example queries (`wb.example_queries()`, thesis Figs. 21 and 22): the punch searched "
                      "on the arms, the walk on the legs. A clip excerpt is the alternative, e.g. "
                      "`{'clip': 'bandai_ds1/dataset-1_punch_normal_002', 'frames': [40, 120], 'figure': 'arms'}`."),
    new_code_cell("db = notebook_database()\nwork = pathlib.Path(tempfile.mkdtemp())\n"
                  "definition = StudyDefinition(\n    name='demo',\n"
                  "    queries=[{'example': 'punch'}, {'example': 'walk'}],   # arms and legs\n"
                  "    pairs=6, seed=1, raters=['ann', 'bob'])\n"
                  "definition.save(work / 'study.yaml')\n"
                  "assemblies = StudyAssemblies(StudyDefinition.load(work / 'study.yaml'), db)\n"
                  "print(len(assemblies), 'assemblies')\nassemblies.table[['assembly_id', 'table', 'query']]"),
    new_markdown_cell("## Two simulated raters, through the session API\n\nA person would display "
                      "`RaterWidget(session, sources=True)` and click; here each rater marks by a rule "
                      "(ann accepts when the assembly is not much jerkier than its base, bob is stricter)."),
    new_code_cell("ratings = work / 'ratings.jsonl'\nres, src = assemblies.metrics()\n"
                  "base_jerk = src[src.role == 'base'].set_index('assembly_id')['jerk_m_s3']\n"
                  "jerk = res.set_index('assembly_id')['jerk_m_s3'] / base_jerk\n"
                  "for rater, limit in (('ann', 1.5), ('bob', 1.2)):\n"
                  "    session = RaterSession(assemblies, ratings, rater)\n"
                  "    while not session.done:\n"
                  "        session.mark('O' if jerk[session.current] < limit else 'X')\n"
                  "widget = RaterWidget(RaterSession(assemblies, ratings, 'ann'))   # all marked: says so\n"
                  "print(widget.heading.value)\nmarks = final_marks(ratings)\nprint(len(marks), 'marks')"),
    new_markdown_cell("## The new study's tables (same form as the replay)"),
    new_code_cell("for t in study_tables(marks):\n    print(t, end='\\n\\n')"),
    new_markdown_cell("## The automatic rater\n\nRule: **X when any of five naturalness metrics of the assembly "
                      "(foot skate, maximum penetration, jerk, largest frame step, border jump) exceeds the 99th "
                      "percentile of that metric over its query's source clips on the assembly's rig**, O otherwise. "
                      "The sources are every hit of the query, each measured exactly as an assembly with it as base "
                      "is (the same frames, figure joints and borders); per rig because the metrics depend on the "
                      "frame rate. 99 so that, by the union bound, at most 5 × 1 % of the sources themselves fail: "
                      "the first table checks that on the sources."),
    new_code_cell("from workbench.eval.study import calibrate_thresholds, source_acceptance\n"
                  "calibration = assemblies.calibration_metrics()\nthresholds = calibrate_thresholds(calibration)\n"
                  "print(source_acceptance(calibration, thresholds)[['sources', 'accepted', 'share_accepted']])\n"
                  "thresholds"),
    new_code_cell("auto = rate_automatically(assemblies, ratings)\nmarks = final_marks(ratings)\n"
                  "print(auto.groupby('query')['mark'].value_counts().unstack(fill_value=0))\n"
                  "for t in study_tables(marks[marks.rater == 'auto']):\n    print(t, end='\\n\\n')\n"
                  "kappa_table(marks)"),
]
nb = new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                        "language": "python"}})
path = Path(__file__).resolve().parents[1] / "05_rater_study.ipynb"
nbformat.write(nb, path)
print(path)
