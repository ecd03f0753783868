name: short_fast
description: Two fast UAVs and four UGVs over a short window on wooded ground.
seed: 42
time: {start_s: 600, end_s: 1500, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 1.0, speed_std_mps: 0.3, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain:
  kind: generated
  seed: 42
  size_m: 12000
  resolution_m: 20
  relief_m: 40
  relief_scale_m: 1500
  tree_fraction: 0.1
  tree_scale_m: 250
  obstacle_count: 3
  obstacle_radius_m: 120
team:
  uavs: {count: 2, speed_mps: 80, radius_m: 40}
  ugvs: {count: 4, speed_mps: 4, radius_m: 10}
method: proposed_plus
