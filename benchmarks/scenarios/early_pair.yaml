name: early_pair
description: >-
  Two fast UAVs (80 m/s, 40 m) and ten UGVs (8 m/s, 10 m) called early: the search runs
  from 1800 s to 4800 s after the target left the LKP. Flat open ground, one target.
seed: 21
time: {start_s: 1800, end_s: 4800, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 16000, resolution_m: 20}
team:
  uavs: {count: 2, speed_mps: 80, radius_m: 40}
  ugvs: {count: 10, speed_mps: 8, radius_m: 10}
method: proposed_plus
