"""Run the built-in studies in full and write their results under docs/convergence/.

    python benchmarks/run_studies.py [names...]

Expected run time on 2 cores: about ten minutes for the first four, and about 17
minutes more for the cylinder (998 s, sharing the cores with one other run).
"""

import sys
import time

from taichi_mr.studies.builtin import STUDIES
from taichi_mr.studies.study import run_study, write_results

names = sys.argv[1:] or list(STUDIES)
for name in names:
    start = time.perf_counter()
    study = STUDIES[name]
    rows = run_study(study)
    orders = write_results(study, rows, f"docs/convergence/{name}")
    print(f"{name}: orders {orders}, {time.perf_counter() - start:.0f} s", flush=True)
