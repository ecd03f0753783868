name: geo_example
description: >-
  A geo-referenced search: the LKP in latitude/longitude, elevation from a GeoTIFF in UTM
  zone 10N, tree cover from an ESA WorldCover-style land-cover raster in longitude/latitude,
  and a lake and a cliff line from GeoJSON. The relief is synthetic (made by
  python -m wisar_msgs_py.geo_example), placed at 47.25 N, 121.4 W. Two UAVs (50 m/s, 30 m,
  at 80 m and 100 m above take-off) and six UGVs (5 m/s, 10 m).
seed: 4725
time: {start_s: 3600, end_s: 7200, step_s: 1.0, lkp_utc: "2024-07-14T09:30:00Z"}
lkp: {lat: 47.25, lon: -121.4}
target:
  speed_mean_mps: 0.7
  speed_std_mps: 0.23
  sigma_theta_rad: 1.0471975512   # pi/3
  d_max_m: 100
  true_count: 1
  false_count: 1
terrain: {kind: geotiff, path: geo_example_dem.tif, size_m: 14000, resolution_m: 20}
trees: {path: geo_example_landcover.tif, values: [10]}
obstacles: {path: geo_example_obstacles.geojson}
team:
  uavs:
    speed_mps: 50
    radius_m: 30
    vehicles: [{altitude_m: 80}, {altitude_m: 100}]
  ugvs: {count: 6, speed_mps: 5, radius_m: 10}
method: proposed
curves: {samples: 10000}
