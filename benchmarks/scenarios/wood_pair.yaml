name: wood_pair
description: Two UAVs and five UGVs over wooded hilly ground, one false target.
seed: 33
time: {start_s: 3000, end_s: 6600, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 1}
terrain:
  kind: generated
  seed: 33
  size_m: 16000
  resolution_m: 20
  relief_m: 60
  relief_scale_m: 1500
  tree_fraction: 0.25
  tree_scale_m: 250
  obstacle_count: 4
  obstacle_radius_m: 150
team:
  uavs: {count: 2, speed_mps: 50, radius_m: 30}
  ugvs: {count: 5, speed_mps: 5, radius_m: 10}
method: proposed_plus
