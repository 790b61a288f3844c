"""Print GT affordance visibility after ATAP's views vs as many random feasible views (occluded mug scenes).

Run: .venv/bin/python benchmarks/bench_active_vs_random.py [N_SCENES]
"""

import sys

from atap.eval.active_vs_random import compare_visibility

n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
res = compare_visibility(range(0, 200), max_scenes=n)
print(f"{len(res['rows'])} occluded mug scenes: mean affordance visibility ATAP {res['atap_mean']:.3f} "
      f"vs random {res['random_mean']:.3f}")
