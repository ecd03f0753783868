name: ugv_heavy
description: One slow UAV and twelve strong UGVs on flat open ground.
seed: 41
time: {start_s: 1800, end_s: 4500, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.6, speed_std_mps: 0.2, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 16000, resolution_m: 20}
team:
  uavs: {count: 1, speed_mps: 30, radius_m: 20}
  ugvs: {count: 12, speed_mps: 8, radius_m: 20}
method: proposed_plus
