name: clue_flat
description: >-
  Example 1's team and target model (paper Section 5.1) on flat open ground, with one clue
  40 s into the search: the target was at (300, -500) 600 s earlier. Used by
  benchmarks/bench_replan.py for the cost of a clue re-plan.
seed: 39759
time: {start_s: 8000, end_s: 11000, step_s: 1.0}
lkp: [0, 0]
target:
  speed_mean_mps: 0.5
  speed_std_mps: 0.166
  sigma_theta_rad: 1.0471975512   # pi/3
  d_max_m: 100
  true_count: 1
  false_count: 1
terrain: {kind: flat, size_m: 20000, resolution_m: 20}
team:
  uavs: {count: 3, speed_mps: 100, radius_m: 30, ranges_pct: [[0, 48], [48, 78], [78, 100]]}
  ugvs: {count: 10, speed_mps: 10, radius_m: 5, curves_pct: [10, 30, 50, 70, 90], per_curve: [1, 2, 2, 2, 3]}
method: proposed
clues:
  - {t_s: 8040, position: [300, -500], age_s: 600}
