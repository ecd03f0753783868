name: forest_four
description: >-
  Four UAVs (60 m/s, 35 m) and eight UGVs (6 m/s, 15 m) over wooded, hilly ground with
  obstacles: the search runs from 2700 s to 6300 s. One true and one false target; a UAV
  cannot see a target under the trees (a fifth of the ground).
seed: 23
time: {start_s: 2700, end_s: 6300, step_s: 1.0}
lkp: [0, 0]
target: {speed_mean_mps: 0.7, speed_std_mps: 0.23, sigma_theta_rad: 1.0471975512, d_max_m: 100,
         true_count: 1, false_count: 1}
terrain:
  kind: generated
  seed: 23
  size_m: 16000
  resolution_m: 20
  relief_m: 80
  relief_scale_m: 1500
  tree_fraction: 0.2
  tree_scale_m: 250
  obstacle_count: 6
  obstacle_radius_m: 150
team:
  uavs: {count: 4, speed_mps: 60, radius_m: 35}
  ugvs: {count: 8, speed_mps: 6, radius_m: 15}
method: proposed_plus
