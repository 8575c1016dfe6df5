# The paper's section 3 (Table 1, Figures 3-7), in simulation: omega straight from the laser.
#
#   hard-wired runs -> MCAP -> 11 coarse-coded sectors -> degree-2 candidates, no lags (78)
#   -> OPE for omega (Table 1) -> Spearman with the hard-wired omega on 60 trajectories
#   -> closed loop from 20 region-A and 16 region-B starts -> deviations, U test
name: door_raw
description: omega from 11 coarse-coded laser sectors (Table 1), its imitation and generalisation.
stages:
  - id: train_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: 1}
  - id: train_logs
    uses: ingest.mcap
    inputs: {files: train_runs}
  - id: train_sectors
    uses: laser.coarse_code
    inputs: [train_logs]
    with: {sectors: 11, range_max: 4.0, drop_ranges: true}
  - id: terms
    uses: narmax.regressors
    inputs: [train_sectors]
    with: {inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}
  - id: omega_model
    uses: narmax.ope
    inputs: [terms]
    with: {criterion: bic, max_terms: 78}

  # --- imitation (section 3.4.1): the model fed the hard-wired runs' scans, 60 trajectories --
  - id: imitation_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 60, controller: hardwired, seed: 6, plot: false}
  - id: imitation_logs
    uses: ingest.mcap
    inputs: {files: imitation_runs}
  - id: imitation_sectors
    uses: laser.coarse_code
    inputs: [imitation_logs]
    with: {sectors: 11, range_max: 4.0, drop_ranges: true}
  - id: imitation
    uses: narmax.validate
    inputs: {models: [omega_model], data: imitation_sectors}
    with: {mode: one_step}

  # --- closed loop: the hard-wired v with the model's omega (Figures 4, 7) -------------------
  - id: hardwired_A
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 20, controller: hardwired, seed: 7}
  - id: model_A
    uses: scitos.simulate
    inputs: {models: [omega_model]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 7}
  - id: hardwired_B
    uses: scitos.simulate
    with: {scenario: door, region: B, episodes: 16, controller: hardwired, seed: 8}
  - id: model_B
    uses: scitos.simulate
    inputs: {models: [omega_model]}
    with: {scenario: door, region: B, episodes: 16, controller: model, seed: 8}
  - id: hardwired_vs_model
    uses: scitos.compare
    inputs: {a: hardwired_A.episodes, b: model_A.episodes}
