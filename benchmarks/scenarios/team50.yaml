name: team50
description: >-
  A large team on example1's wilderness: ten UAVs (60 m/s, 30 m) and forty UGVs (6 m/s, 5 m),
  ranges and curves planned. The search starts 8000 s after the target left the LKP and lasts
  3000 s. Used to measure the ROS team's start-up, speed and shutdown at scale.
seed: 39759
time: {start_s: 8000, end_s: 11000, step_s: 1.0}
lkp: [0, 0]
target:
  speed_mean_mps: 0.5
  speed_std_mps: 0.166
  sigma_theta_rad: 1.0471975512   # pi/3
  d_max_m: 100
  true_count: 1
  false_count: 1
terrain:
  kind: generated
  seed: 60
  size_m: 20000
  resolution_m: 20
  relief_m: 120
  relief_scale_m: 1500
  tree_fraction: 0.15
  tree_scale_m: 250
  obstacle_count: 8
  obstacle_radius_m: 150
team:
  uavs: {count: 10, speed_mps: 60, radius_m: 30}
  ugvs: {count: 40, speed_mps: 6, radius_m: 5}
method: proposed
