# How your robot responds to its velocity commands (docs/own-logs.md, "Path B").
#
#   a ROS 1 bag of a base driven around a room (cmd_vel at 20 Hz, odometry at 40 Hz) -> the command
#   in force at each odometry message -> resampled to the controller's 20 Hz -> the last 30% of the
#   recording held out -> candidate ARX terms (lagged commands and odometry twist) -> OPE ->
#   free run on the held-out part, plotted against it -> the response analysed: poles, time constants,
#   static gains, the step response
#
# Run from the repository root: pipe run configs/examples/robot_response.yaml
# The bag is tests/data/own_robot/response.bag (regenerate: python tests/data/own_robot/make_response_bag.py);
# its true response is first-order lags (0.30 s and 0.15 s) seen through odometry scaled by 1.05 and 0.90.
name: robot_response
description: A robot's response to its velocity commands, identified from one recording and free-run validated on its held-out end.
vars:
  bag: tests/data/own_robot/response.bag
stages:
  # --- the command in force at every odometry message (`pipe inspect` suggested these lines) -------
  - id: log
    uses: ingest.topics
    with:
      path: "${bag}"
      clock: /odom                      # one row per odometry message
      columns:
        cmd_v: /cmd_vel.linear.x
        cmd_w: /cmd_vel.angular.z
        odom_v: /odom.twist.twist.linear.x
        odom_w: /odom.twist.twist.angular.z
      time_source: log                  # Twist has no header: one clock (the recorder's) for both

  # --- to the controller's step: the latest row at or before each 50 ms tick -----------------------
  - id: steps
    uses: table.resample
    inputs: [log]
    with: {rate: 20.0, rule: latest}

  # --- one recording: hold out its last 30% (lags never cross from one part into the other) --------
  - id: split
    uses: table.split
    inputs: [steps]
    with: {how: time, fraction: 0.3}

  # --- ARX candidates: commands at k-1, k-2 and the odometry twist at k-1, k-2, degree 2 -----------
  - id: terms
    uses: narmax.regressors
    inputs: [split.train]
    with:
      inputs: [cmd_v, cmd_w]
      output: [odom_v, odom_w]
      input_lags: [1, 2]                # a command acts from its tick on: no lag 0
      output_lags: 2
      degree: 2
  - id: response
    uses: narmax.ope
    inputs: [terms]
    with: {criterion: bic, selection: {method: one_step}}  # the structure: exactly the true lags (docs/identification.md, "structure or simulation")

  # --- free run on the held-out end, reset from real data, plotted against it ----------------------
  - id: validate
    uses: narmax.validate
    inputs: {models: [response], data: split.valid}
    with: {mode: both, plot: true}

  # --- the identified response read as a dynamic system: poles, time constants, gains, step response -
  - id: analyze
    uses: narmax.analyze
    inputs: [response]
    with: {plot: true}                  # around the training mean of the commands (operating_point: to choose)
