name: late_lone
description: >-
  One slow UAV (30 m/s, 25 m) and six UGVs (4 m/s, 10 m) arriving late: the search runs
  from 7200 s to 10800 s, for a slower walker (0.5 m/s). Flat open ground, one target.
seed: 22
time: {start_s: 7200, end_s: 10800, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.5, speed_std_mps: 0.166, sigma_theta_rad: 1.0471975512,
         d_max_m: 100, true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 16000, resolution_m: 20}
team:
  uavs: {count: 1, speed_mps: 30, radius_m: 25}
  ugvs: {count: 6, speed_mps: 4, radius_m: 10}
method: proposed_plus
