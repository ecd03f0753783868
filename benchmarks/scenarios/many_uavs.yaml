name: many_uavs
description: Six UAVs and three UGVs, called late, over hilly ground.
seed: 43
time: {start_s: 8000, end_s: 11600, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.5, speed_std_mps: 0.17, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain:
  kind: generated
  seed: 43
  size_m: 20000
  resolution_m: 20
  relief_m: 80
  relief_scale_m: 1500
  tree_fraction: 0.05
  tree_scale_m: 250
  obstacle_count: 4
  obstacle_radius_m: 150
team:
  uavs: {count: 6, speed_mps: 40, radius_m: 25}
  ugvs: {count: 3, speed_mps: 5, radius_m: 8}
method: proposed_plus
