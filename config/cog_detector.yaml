# Parameters of cog_detector (schema: cog_ros/core/cog/node_params.py).
# Loaded first by the console script; pass your own --params-file to override any of them.
/**/cog_detector:  # any namespace (a bare node name would only match the root namespace)
  ros__parameters:
    sync:
      queue_size: 10
      exact_sync: false
      slop_s: 0.02            # colour image, depth image and camera_info
      reliable_inputs: false
      process_every_set: false  # true: every set, in order (replay); false: newest only, worker thread
    diagnostics:
      period_s: 1.0
    gravity:
      use_imu: true           # gravity from the imu topic's orientation
      camera_pitch_deg: 0.0   # used when use_imu is false (positive = looking down)
      camera_roll_deg: 0.0
      max_imu_age_s: 1.0
    model_dir: ''             # '' = the packaged models/ (trained on synthetic scenes only)
    # the 10 large categories, five more floor-standing ones (door: not in the cascade), then
    # the small objects searched on the large ones' support surfaces
    categories: [bathtub, bed, bookshelf, chair, desk, dresser, night_stand, sofa, table, toilet,
                 box, counter, door, garbage_bin, sink, lamp, monitor, pillow, tv]
    detection:
      max_detections: 5       # per category and frame
      nms_iou: 0.25
      published_nms_iou: 0.15  # full: after the cascade re-ranks, one category's boxes overlap at most this (chosen on val200)
      min_confidence: 0.2     # calibrated per category (model JSON 'calibration'); 0 keeps all
      pre_nms: 500            # best windows per category entering the NMS
      threads: 2              # yaws scored in parallel (the boxes do not depend on it)
      max_depth_m: 8.0        # depth clamped here, as the SUN RGB-D toolbox does
      refine_iterations: 0    # local size/position/yaw refinement rounds per kept box
      time_budget_s: 5.0      # past this, remaining yaws are skipped (counted partial time_budget)
      stage: full             # full: context cascade (<model_dir>/cog_context) | first: first stage only
      candidates: 10          # first-stage boxes per category the cascade (full) and latent surfaces rescore
      candidate_min_confidence: 0.0  # full: first-stage confidence a candidate needs
      keep_first_stage: true  # full: never below the first-stage confidence (no box the first stage publishes is lost)
      first_stage_floor_inside: 0.5  # full: ... unless half its volume lies inside a surer box of another category (a desk in a bed)
      support_min_confidence: 0.2  # small-object models (pillow, lamp, ...) search the surfaces of large boxes this confident (below min_confidence: unpublished ones too)
      # supports: on the large boxes' surfaces | room: on every horizontal surface | per category
      small_object_search: 'lamp:room,monitor:room'  # (chosen on val200; models/README.md)
