name: strong_flat
description: Three fast UAVs and six UGVs called early on flat open ground.
seed: 31
time: {start_s: 1800, end_s: 5400, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 16000, resolution_m: 20}
team:
  uavs: {count: 3, speed_mps: 70, radius_m: 35}
  ugvs: {count: 6, speed_mps: 6, radius_m: 10}
method: proposed_plus
