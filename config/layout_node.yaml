# Parameters of layout_node (schema: cog_ros/core/layout/node_params.py).
# Loaded first by the console script; pass your own --params-file to override any of them.
/**/layout_node:  # any namespace (a bare node name would only match the root namespace)
  ros__parameters:
    sync:
      queue_size: 10
      exact_sync: false
      slop_s: 0.02            # depth image and its camera_info
      reliable_inputs: false
      process_every_set: false  # true: every set, in order (replay); false: newest only, worker thread
    diagnostics:
      period_s: 1.0           # counters on /diagnostics (handled, published, dropped by reason)
    method: manhattan         # manhattan (learned model) | heuristic (room.*) | planefit (planefit.*)
    model_file: ''            # manhattan: model .npz (+ .json); '' = packaged models/layout_manhattan
    room:                     # heuristic Manhattan room box (cog_ros/core/layout/room_box.py)
      floor_quantile: 0.001
      ceiling_quantile: 0.999
      wall_quantile: 0.01
      orientations: 18        # wall orientations tried in [0, 90) degrees
      wall_band_m: 0.15
      min_points: 500
      max_points: 60000
    planefit:                 # plane-fit room box (cog_ros/core/layout/plane_fit.py)
      normal_tolerance_deg: 20.0
      bin_m: 0.05
      min_plane_share: 0.03
      max_beyond_share: 0.02
      fallback_quantile: 0.99
      min_points: 500
      max_points: 20000
    gravity:
      use_imu: true           # gravity from the imu topic's orientation
      camera_pitch_deg: 0.0   # used when use_imu is false (positive = looking down)
      camera_roll_deg: 0.0
      max_imu_age_s: 1.0
    detections:               # cog_detector's boxes as context of a second-stage model (train layout --context)
      use: false              # true: subscribe to cuboids (MarkerArray); method manhattan then runs models/layout_context (or model_file)
      max_age_s: 2.0          # latest boxes stamped within this of the depth frame (the detector lags it)
