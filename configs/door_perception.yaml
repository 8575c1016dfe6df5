# The paper's section 4.3 (Tables 5-6, Figures 16-17), in simulation: perception models.
#
#   hard-wired runs -> MCAP -> door features -> d_k, alpha_k, beta_k from (d, alpha, beta, v, omega)
#   at k-1 (Table 5) -> free-run validation reset at each episode start (Table 6, Figure 16)
#   -> blind traversal: the controller fed the perception models after one scan (Figure 17)
#
# Identifiability: in a closed loop the commands are exact functions of the scan (v = d/40 + 1/10,
# omega = beta/2 - alpha/4), so v(k-1) and omega(k-1) are linear combinations of d, alpha, beta at
# k-1 and OPE reports them as aliases: from such data no model can tell the effect of an action
# from that of the state. The paper's robot had that variability for free (actuation, a real
# room); here the perception models learn from runs whose commands carry some noise, as a human
# demonstrator's would (`command_noise`), and the controller from noise-free runs.
name: door_perception
description: Perception models of (d, alpha, beta), their free-run validation and a blind traversal.
stages:
  - id: train_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: 1}
  - id: train_logs
    uses: ingest.mcap
    inputs: {files: train_runs}
  - id: train_features
    uses: door.features
    inputs: [train_logs]
  - id: explore_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: 11,
           command_noise: [0.03, 0.15]}
  - id: explore_logs
    uses: ingest.mcap
    inputs: {files: explore_runs}
  - id: explore_features
    uses: door.features
    inputs: [explore_logs]
  - id: perception_terms
    uses: narmax.regressors
    inputs: [explore_features]
    with: {inputs: [v, omega], input_lags: [1], output: [d, alpha, beta], output_lags: 1, degree: 1}
  - id: perception
    uses: narmax.ope
    inputs: [perception_terms]
    with: {criterion: bic}

  # --- the controller models (Table 2), identified from the same runs ------------------------
  - id: controller_terms
    uses: narmax.regressors
    inputs: [train_features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2}
  - id: controller
    uses: narmax.ope
    inputs: [controller_terms]
    with: {criterion: bic}

  # --- free-run validation on 20 fresh runs (Table 6, Figure 16) -----------------------------
  - id: check_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 20, controller: hardwired, seed: 2, plot: false}
  - id: check_logs
    uses: ingest.mcap
    inputs: {files: check_runs}
  - id: check_features
    uses: door.features
    inputs: [check_logs]
  - id: validate
    uses: narmax.validate
    inputs: {models: [perception], data: check_features}
    with: {mode: free_run}

  # --- blind traversal (Figure 17) and the same starts with real perception ------------------
  - id: blind_runs
    uses: scitos.simulate
    inputs: {models: [controller, perception]}
    with: {scenario: door, region: A, episodes: 23, controller: blind, seed: 3}
  - id: sighted_runs
    uses: scitos.simulate
    inputs: {models: [controller]}
    with: {scenario: door, region: A, episodes: 23, controller: model, seed: 3}
  - id: sighted_vs_blind
    uses: scitos.compare
    inputs: {a: sighted_runs.episodes, b: blind_runs.episodes}
