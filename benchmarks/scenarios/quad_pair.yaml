name: quad_pair
description: Four UAVs and two UGVs on flat open ground, called an hour after the person was lost.
seed: 44
time: {start_s: 3600, end_s: 7200, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 0}
terrain: {kind: flat, size_m: 16000, resolution_m: 20}
team:
  uavs: {count: 4, speed_mps: 50, radius_m: 30}
  ugvs: {count: 2, speed_mps: 5, radius_m: 10}
method: proposed_plus
