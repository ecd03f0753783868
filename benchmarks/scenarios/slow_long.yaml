name: slow_long
description: One slow UAV and ten slow UGVs over a long late window on flat ground.
seed: 32
time: {start_s: 3600, end_s: 9000, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 20000, resolution_m: 25}
team:
  uavs: {count: 1, speed_mps: 30, radius_m: 25}
  ugvs: {count: 10, speed_mps: 3, radius_m: 8}
method: proposed_plus
