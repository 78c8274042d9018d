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
      process_every_set: false  # true: every set, in order (replay); false: newest only, worker thread
    diagnostics:
      period_s: 1.0           # counters on /diagnostics (handled, published, dropped by reason)
    algorithm:
      method: cascade         # cascade (ego-motion + per-object motions) | ego_motion | baseline
      stereo:                 # OpenCV StereoSGBM on the rectified pair
        min_disparity_px: 0
        num_disparities_px: 192
        block_size_px: 5
        match_on: grey        # grey | colour (grey: 10.0 % vs 15.8 % D1-all on KITTI dev frames)
        p1_px2: 24            # P1 = p1_px2 * block_size^2 (the classic 8 * 3 channels)
        p2_px2: 96            # P2 = p2_px2 * block_size^2 (32 * 3)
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
        dis_finest_scale: 0   # full resolution (the medium preset stops at 1); -1 = preset
      ground:                 # disparity floor: no surface is seen below the ground plane
        enabled: true
        lower_rows_fraction: 0.5  # RANSAC plane fit on the lower half of the rows
        ransac_iterations: 500
        inlier_px: 1.0
        min_inlier_fraction: 0.2  # else no ground (indoors, a wall ahead): nothing changes
        floor_margin_px: 1.0  # holes and estimates raised to the plane minus this
        shadow_px: 1.0        # moving pixels this close to the plane are road (a moving shadow)
      ego_motion:             # camera motion: PnP-RANSAC on first-frame points + flow matches
        sample_step_px: 4
        min_disparity_px: 1.0
        ransac_reprojection_px: 1.5
        ransac_iterations: 300
        min_inliers: 50
      fusion:                 # moving = flow trusted (forward-backward) but not rigid
        moving_residual_px: 2.0   # fusion, objects, temporal: cog-ros train sceneflow, road seed 77
        forward_backward_px: 1.0
        moving_open_px: 9
      objects:                # rigid motion per moving segment (thesis Eq. 4.5)
        min_object_px: 800
        max_fit_points: 3000
        ransac_reprojection_px: 2.0
        charbonnier_nu: 1.0
        grow_px: 0            # grow into unexplained pixels of the object's disparity (+-5 %)
        grow_disparity_ratio: 0.05
        instance_moving_fraction: 0.25  # use_segmentation: an instance moves if this much of it does
        refine:               # GrabCut + the thesis' CRF per moving segment (last pass)
          iterations: 1       # GrabCut iterations, in the last pass (3: same accuracy, +0.5 s); 0 = off
          margin_px: 30       # the mask grows at most this far beyond the segment's box
          disparity_ratio: 0.2  # refined pixels within +-20 % of the segment's disparity
          crf: true           # then the thesis' CRF (Eqs. 4.1-4.2) on the GrabCut mask
          crf_joint: true     # the second frame's mask inferred with the first (one graph cut over both, thesis 4.3)
          crf_weights: [1.8571, 1.3856, 0.5221, 1.0099, 0.6043, 2.9474, -0.045, 0.3937, 1.0118, -1.4055, 1.4527]  # cog-ros train segmentation --joint
          crf_distance_scale_px: 5.0  # sigmoid(signed distance to the border / this)
          crf_sigma_img: 30.0         # exp(-|RGB difference| / this)
          crf_sigma_disp_px: 2.0      # exp(-|disparity difference| / this)
          crf_band_px: 15.0           # pixels farther from the border keep the mask
          instances: false    # true: refine left/segmentation's instances too (a real segmenter's masks)
      recovery:               # last pass: objects the optical flow lost, from SIFT matches
        enabled: true
        min_region_px: 1500   # untrusted regions (or instances) at least this large
        open_px: 9
        untrusted_fraction: 0.5  # instance maps: an instance without a motion, mostly untrusted
        search_columns_px: 250  # second-image window around the region box
        search_rows_px: 60
        ratio_test: 0.8
        min_inliers: 20
        min_cost_gain: 0.3    # kept only if 30 % below the current flow's photometric cost
        disparity_ratio: 0.2  # the recovered mask: within +-20 % of the region disparity
        mask_margin_px: 20
      silhouette:             # last pass: motions refitted to the second-frame mask when the flow fit is off (Eq. 4.10)
        enabled: true
        alpha: 0.5            # weight of S(M) * C(S2) against C(S(M)) * S2
        max_cost: 0.5         # chamfer cost (px) above which the motion is refitted (thesis: 0.5)
        box_margin_px: 10
        max_points: 20000
        coarse_step_m: 0.5    # Nelder-Mead: first simplex, then one 10x finer
        coarse_step_rad: 0.05
        max_evaluations: 300
        keep_ratio: 0.5       # the refit is kept if its cost is at most half the flow fit's
        rotation_prior: 1.0
        min_photometric_gain: 0.2  # ... and if it explains the appearance 20 % better (grey difference)
      segment_stereo:         # last pass: each object's (or instance's) own stereo CRF, thesis 4.2.2
        enabled: true
        smoothness_per_m: 256.0  # tau, Eq. 4.4: cost per metre of neighbour depth difference
        grey_weight: 0.1      # data term: 7x7 census Hamming + this x truncated grey difference
        grey_truncation: 30.0
        range_ratio: 0.3      # labels: the segment's 5-95 % disparities widened by 30 %
        step_px: 0.5          # finest label step (at most 64 labels)
        min_segment_px: 800
        temporal_per_m: 8.0   # tau_2, Eq. 4.9: per metre between a label's moved depth and the second pair's; 0 = off
        temporal_truncation_m: 2.0
        temporal_link: projection  # projection (the label's moved point) | flow (the optical-flow match, as the thesis writes Eq. 4.9)
        plane_per_px: 0.0     # slanted-plane fill of textureless pixels (per px from the segment's plane); 0 = off
        plane_texture_grey: 4.0  # textureless: 5x5 grey standard deviation below this
      iterations: 2           # cascade passes (1-3); later ones fill stereo holes from the second pair
      temporal:
        round_trip_px: 0.5    # ... when the point, moved back by its motion, lands this close
      flow_refinement:        # last pass: flow CRF around the final motion flow, thesis 4.2.4 (Fl-all 3.92 -> 3.87 KITTI dev)
        enabled: true
        downsample: 4         # the flow CRF runs on every 4th pixel in x and y
        radius_px: 2          # labels: integer offsets within +-2 px of the motion flow
        census_radius_px: 3   # matching cost: 7x7 census Hamming + grey_weight x truncated grey difference
        grey_weight: 0.1
        grey_truncation: 30.0
        eta_1_per_px: 4.0     # Eq. 4.6: per px of offset from the motion flow (costs in census bits); tuned on road seeds 2018, 77
        eta_2_per_px: 4.0     # Eq. 4.7: per px of flow difference between grid neighbours of one segment
        bp_iterations: 2      # 2-5: same accuracy on the road scenes; each ~0.04 s at 1242x375
        occlusion_disparity_px: 1.0  # a match also hit by a point 1 px nearer is occluded: no data term
        fusion: false         # Eq. 4.8, refined or motion flow per pixel: off, it undid right refinements out of frame
        omega_1_per_px: 4.0   # fusion: out-of-frame matches pay this per px from the motion flow
        omega_2_per_px: 1.0   # fusion: per px of flow difference between neighbours of one segment
        fusion_window_px: 5   # fusion matching costs averaged over a 5x5 box
        fusion_iterations: 5
        interpolation_sigma_grey: 0.0  # edge-aware (joint bilateral) upsampling of the corrections; 0 = bilinear
    max_frame_gap_s: 0.5      # no flow across gaps longer than this (dropouts, bag jumps)
    publish_color: true
    use_segmentation: false   # true: + left/segmentation instance ids, one motion per instance
