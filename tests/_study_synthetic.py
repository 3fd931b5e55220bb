"""A synthetic study for rater-session tests: assemblies that are small walking stick figures
(no database), ids ``P1-0000`` .. and ``W1-0001`` .., alternating between two tables; and the
rule the scripted raters mark by."""
from __future__ import annotations

import numpy as np
import pandas as pd
from browser.synthetic import FakeMotion, walking_figure


class SyntheticAssemblies:
    """``n`` assemblies of study ``study``: even ones query P1 (table punch), odd ones W1 (walk)."""

    def __init__(self, n: int = 30, study: str = "synthetic", seed: int = 7):
        self.study, self.seed = study, seed
        q = np.where(np.arange(n) % 2 == 0, "P1", "W1")
        self.table = pd.DataFrame({"assembly_id": [f"{a}-{i:04d}" for i, a in enumerate(q)],
                                   "table": np.where(q == "P1", "punch", "walk"), "query": q})
        self.served: list[str] = []

    def motion(self, assembly_id: str) -> FakeMotion:
        self.served.append(assembly_id)
        i = int(assembly_id[-4:])
        return FakeMotion(walking_figure(12 + i % 5, 30.0), fps=30.0, source="hidden.bvh")

    def sources(self, assembly_id: str) -> tuple[FakeMotion, FakeMotion]:
        return self.motion(assembly_id), self.motion(assembly_id)


def scripted_mark(assembly_id: str, rater: str) -> str:
    """What a scripted rater marks: X for every third assembly (shifted by one for rater 'b')."""
    return "X" if (int(assembly_id[-4:]) + (rater == "b")) % 3 == 0 else "O"
