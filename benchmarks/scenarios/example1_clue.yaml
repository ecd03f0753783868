name: example1_clue
description: >-
  example1 with one clue at 8040 s (position [300, -500] m, 600 s old): the ROS team re-plans once (benchmarks/bench_team.py, clue against no clue).
  The rest as example1:
  Paper Section 5.1, example 1. UAV-1 finds the true target directly and the nearest UGV confirms it. Three UAVs (100 m/s, 30 m) on fixed ranges 0-48,
  48-78 and 78-100 %; ten UGVs (10 m/s, 5 m) on the 10/30/50/70/90 % curves (1, 2, 2, 2, 3
  vehicles). Generated wilderness with relief, tree stands and obstacles. One true and one
  false target, both from the LKP.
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
terrain:
  kind: generated
  seed: 60
  size_m: 20000
  resolution_m: 20
  relief_m: 120
  relief_scale_m: 1500
  tree_fraction: 0.15
  tree_scale_m: 250
  obstacle_count: 8
  obstacle_radius_m: 150
team:
  uavs: {count: 3, speed_mps: 100, radius_m: 30, ranges_pct: [[0, 48], [48, 78], [78, 100]]}
  ugvs: {count: 10, speed_mps: 10, radius_m: 5, curves_pct: [10, 30, 50, 70, 90], per_curve: [1, 2, 2, 2, 3]}
method: proposed
clues:
  - {t_s: 8040, position: [300, -500], age_s: 600}
