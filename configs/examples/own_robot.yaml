# Your own robot's bags to an identified, validated controller model (docs/own-logs.md).
#
#   ROS 1 bags of a robot that is not the Scitos (1,081-beam 270-degree laser at 8 Hz, controller
#   at 4 Hz) -> scans with the command in force and the pose from /tf -> resampled to the
#   controller's 4 Hz -> door features from the beam angles -> candidate terms -> OPE for v and
#   omega -> validation on two other runs
#
# Run from the repository root: pipe run configs/examples/own_robot.yaml
# The bags are tests/data/own_robot/*.bag (regenerate: python tests/data/own_robot/make_bag.py).
name: own_robot
description: Door-traversal controller of a robot of one's own, identified from its ROS 1 bags.
vars:
  bags: tests/data/own_robot
stages:
  # --- read the bags: one row per scan, the command in force and the pose at its time ----------
  - id: train_scans
    uses: ingest.rosbag
    with:
      path: "${bags}/train.bag"
      topics: {scan: /front_laser/scan, cmd: /mobile_base/cmd_vel, pose: /tf}
      pose_frame: base_link      # the base's pose in odom, from the /tf transforms
      episodes: gap              # three runs in one bag, a pause between them
      gap: 1.0
  - id: check_scans
    uses: ingest.rosbag
    with:
      path: "${bags}/check.bag"
      topics: {scan: /front_laser/scan, cmd: /mobile_base/cmd_vel, pose: /tf}
      pose_frame: base_link
      episodes: gap
      gap: 1.0

  # --- to the controller's step: the latest scan at or before each 250 ms tick -----------------
  #     (what the controller read; a scan between ticks is paired with an older scan's command)
  - id: train_steps
    uses: table.resample
    inputs: [train_scans]
    with: {rate: 4.0, rule: latest}
  - id: check_steps
    uses: table.resample
    inputs: [check_scans]
    with: {rate: 4.0, rule: latest}

  # --- door features (d, alpha, beta) from each scan's own beam angles -------------------------
  - id: train_features
    uses: door.features
    inputs: [train_steps]
    with: {drop_ranges: true}
  - id: check_features
    uses: door.features
    inputs: [check_steps]
    with: {drop_ranges: true}

  # --- identification: v and omega from (d, alpha, beta), no lags, degree 2 --------------------
  - id: terms
    uses: narmax.regressors
    inputs: [train_features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2}
  - id: controller
    uses: narmax.ope
    inputs: [terms]
    with: {criterion: bic}

  # --- validation on the runs of the other bag ----------------------------------------------------
  - id: validate
    uses: narmax.validate
    inputs: {models: [controller], data: check_features}
    with: {mode: one_step, plot: false}
