# Parameters of scene_flow_node (schema: cog_ros/core/scene_flow/node_params.py).
# Loaded first by the console script; pass your own --params-file to override any of them.
# ROS parameter types are strict: write floats with a decimal point.
/**/scene_flow_node:  # any namespace (a bare node name would only match the root namespace)
  ros__parameters:
    sync:
      queue_size: 10          # messages kept per input while waiting for a match
      exact_sync: false       # true: identical stamps required (stereo drivers usually do this)
      slop_s: 0.02            # approximate sync: max stamp spread inside one stereo set
      reliable_inputs: false  # true: RELIABLE subscriptions (bag replay); false: sensor-data QoS
    diagnostics:
      period_s: 1.0           # counters on /diagnostics (handled, published, dropped by reason)
    algorithm:
      stereo:                 # OpenCV StereoSGBM on the rectified colour pair
        min_disparity_px: 0
        num_disparities_px: 192
        block_size_px: 5
        p1_per_channel_px2: 8
        p2_per_channel_px2: 32
        uniqueness_ratio_pct: 10
        disp12_max_diff_px: 1
        speckle_window_px: 100
        speckle_range_px: 2
        pre_filter_cap: 63
        mode: sgbm_3way       # sgbm | hh | sgbm_3way | hh4
        pad_left: true
      flow:
        method: dis           # dis | deepflow | farneback
        dis_preset: medium    # ultrafast | fast | medium
        dis_variational_iterations: 5
    max_frame_gap_s: 0.5      # no flow across gaps longer than this (dropouts, bag jumps)
    publish_color: true
