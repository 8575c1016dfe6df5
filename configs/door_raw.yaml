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
    with: {criterion: bic, selection: {method: one_step}, max_terms: 78}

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

  # --- the improved setup (issue 13), beside the paper's -------------------------------------
  # Rule, on training data only: bench/ablation_region_b.py fits every candidate setup
  # (coarse-coding statistic and no-return coding, criterion, pruning, degree, field of view,
  # sector count, mirror images, training coverage: more starts, a noisy demonstrator) on
  # region-A runs and drives it from 20 held-out region-A starts (seed 3, never a test start);
  # kept: the most held-out successes, then the smallest held-out median deviation, then the
  # fewest terms. That is the paper's setup trained on 60 region-A starts instead of 23.
  # select_A / select_A_plus rerun the rule's check for both setups.
  - id: train_runs_plus
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 60, controller: hardwired, seed: 1, plot: false}
  - id: train_logs_plus
    uses: ingest.mcap
    inputs: {files: train_runs_plus}
  - id: train_sectors_plus
    uses: laser.coarse_code
    inputs: [train_logs_plus]
    with: {sectors: 11, statistic: mean, no_return: range_max, range_max: 4.0, drop_ranges: true}
  - id: terms_plus
    uses: narmax.regressors
    inputs: [train_sectors_plus]
    with: {inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}
  - id: omega_model_plus
    uses: narmax.ope
    inputs: [terms_plus]
    with: {criterion: bic, selection: {method: one_step}, max_terms: 78}
  - id: imitation_plus
    uses: narmax.validate
    inputs: {models: [omega_model_plus], data: imitation_sectors}
    with: {mode: one_step}
  - id: select_A
    uses: scitos.simulate
    inputs: {models: [omega_model]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 3, plot: false, log: false}
  - id: select_A_plus
    uses: scitos.simulate
    inputs: {models: [omega_model_plus]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 3, plot: false, log: false}
  - id: model_A_plus
    uses: scitos.simulate
    inputs: {models: [omega_model_plus]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 7,
           coarse_code: {sectors: 11, statistic: mean, no_return: range_max, range_max: 4.0}}
  - id: model_B_plus
    uses: scitos.simulate
    inputs: {models: [omega_model_plus]}
    with: {scenario: door, region: B, episodes: 16, controller: model, seed: 8,
           coarse_code: {sectors: 11, statistic: mean, no_return: range_max, range_max: 4.0}}

  # --- designed excitation (issue 25), beside the paper's and the improved setup ---------------
  # The training runs start in region A (seed 1, 60 starts as the improved setup) and are driven
  # by the hard-wired law plus a designed excitation of omega (band-limited Gaussian noise, its own
  # seed, v unexcited), so the robot also sees the door off-axis, from poses the law alone never
  # visits; the label is the demonstrator's command (/demonstrator/cmd_vel), what the law says
  # at every scan the excited robot saw. Runs stop 5 cm short of a wall (excitation.stop_distance).
  # Rule for the excitation, on training data only: a grid of omega standard deviation
  # {0.25, 0.45} rad/s (the largest below the robot's omega_max / 3, and about half of it) x band
  # [0, 0.25] or [0, 0.5] Hz (slow turns that hold an off-axis heading for seconds, or twice as
  # fast); each grid model drives the 20 held-out region-A starts of select_A (seed 3);
  # kept: the most held-out successes, then the smallest held-out median deviation, then the
  # smaller amplitude. Region-B starts are never used in training or selection.
  - id: exc_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 60, controller: hardwired, seed: 1, plot: false,
           excitation: {kind: gaussian, seed: 21, stop_distance: 0.05}}
    matrix: {excitation.amplitude: [[0.0, 0.25], [0.0, 0.45]], excitation.band: [[0.0, 0.25], [0.0, 0.5]]}
  - id: exc_logs
    uses: ingest.mcap
    inputs: {files: exc_runs}
    with: {topics: {cmd: /demonstrator/cmd_vel}}
  - id: exc_sectors
    uses: laser.coarse_code
    inputs: [exc_logs]
    with: {sectors: 11, range_max: 4.0, drop_ranges: true}
  - id: exc_terms
    uses: narmax.regressors
    inputs: [exc_sectors]
    with: {inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}
  - id: exc_model
    uses: narmax.ope
    inputs: [exc_terms]
    with: {criterion: bic, selection: {method: one_step}, max_terms: 78}
  - id: select_A_exc
    uses: scitos.simulate
    inputs: {models: [exc_model]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 3, plot: false, log: false}
  - id: select_exc
    uses: scitos.domain_check
    inputs: {episodes: ["select_A_exc[*].episodes"]}
  # the grid point the rule keeps: 0.25 rad/s, [0, 0.5] Hz (held out: 20 of 20, median deviation
  # 3.7 cm; [0, 0.25] Hz: 20, 6.1 cm; 0.45 rad/s: 20, 7.8 cm and 18), as plain stages: the same
  # parameters and inputs as its grid variant, so they share its cache entries
  - id: train_runs_exc
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 60, controller: hardwired, seed: 1, plot: false,
           excitation: {kind: gaussian, amplitude: [0.0, 0.25], band: [0.0, 0.5], seed: 21, stop_distance: 0.05}}
  - id: train_logs_exc
    uses: ingest.mcap
    inputs: {files: train_runs_exc}
    with: {topics: {cmd: /demonstrator/cmd_vel}}
  - id: train_sectors_exc
    uses: laser.coarse_code
    inputs: [train_logs_exc]
    with: {sectors: 11, range_max: 4.0, drop_ranges: true}
  - id: terms_exc
    uses: narmax.regressors
    inputs: [train_sectors_exc]
    with: {inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}
  - id: omega_model_exc
    uses: narmax.ope
    inputs: [terms_exc]
    with: {criterion: bic, selection: {method: one_step}, max_terms: 78}
  - id: imitation_exc
    uses: narmax.validate
    inputs: {models: [omega_model_exc], data: imitation_sectors}
    with: {mode: one_step}
  - id: model_A_exc
    uses: scitos.simulate
    inputs: {models: [omega_model_exc]}
    with: {scenario: door, region: A, episodes: 20, controller: model, seed: 7}
  - id: model_B_exc
    uses: scitos.simulate
    inputs: {models: [omega_model_exc]}
    with: {scenario: door, region: B, episodes: 16, controller: model, seed: 8}

  # --- the domain check (issue 25): does the first scan say which test starts will fail? -------
  # Score of a start: the nearest-neighbour distance of the model's inputs at its first scan to
  # the model's training data, over the training data's own 0.99 quantile (1 = the domain's edge;
  # plugins/scitos/domain_monitor.py). AUC of that score for failure over the 36 test starts.
  - id: domain_paper
    uses: scitos.domain_check
    inputs: {episodes: [model_A.episodes, model_B.episodes]}
  - id: domain_plus
    uses: scitos.domain_check
    inputs: {episodes: [model_A_plus.episodes, model_B_plus.episodes]}
  - id: domain_exc
    uses: scitos.domain_check
    inputs: {episodes: [model_A_exc.episodes, model_B_exc.episodes]}

  # --- the report -----------------------------------------------------------------------------
  - id: report
    uses: report.markdown
    inputs:
      tables: [omega_model.model, omega_model.path, imitation.metrics, imitation.plot, train_runs.plot,
               hardwired_A.summary, model_A.summary, model_A.plot, hardwired_B.summary, model_B.summary,
               model_B.plot, hardwired_vs_model, omega_model_plus.model, imitation_plus.metrics,
               select_A.summary, select_A_plus.summary, model_A_plus.summary, model_A_plus.plot,
               model_B_plus.summary, model_B_plus.plot, select_exc, omega_model_exc.model, imitation_exc.metrics,
               model_A_exc.summary, model_A_exc.plot, model_B_exc.summary, model_B_exc.plot,
               domain_paper, domain_plus, domain_exc, model_B.episodes, model_B_exc.episodes]
    with:
      title: "Door traversal from 11 coarse-coded laser sectors (Table 1)"
      intro: >
        Reproduces section 3 of the paper in the built-in simulator: omega modelled from the 11
        coarse-coded laser sectors with a regression-less degree-2 polynomial (78 candidates), selected
        by OPE with the BIC, then driven in closed loop with the hard-wired v, inside the training
        region A and outside it (region B). Nothing is tuned to match the paper.
      compare:
        - {quantity: "omega model: number of terms", paper: 49, note: "Table 1 (the paper's own stopping rule)",
           value: {table: omega_model.model, column: term, agg: count}}
        - {quantity: "Spearman, model vs hard-wired omega (60 runs)", paper: 0.937, note: "section 3.4.1",
           value: {table: imitation.metrics, column: spearman}}
        - {quantity: "region A, model: success rate (20 starts)", paper: 1.0, note: "Figure 4: 20/20",
           value: {table: model_A.summary, column: success_rate}}
        - {quantity: "region B, model: success rate (16 starts)", paper: 0.9375, note: "Figure 7: 15/16",
           value: {table: model_B.summary, column: success_rate}}
        - {quantity: "region B, hard-wired: success rate (16 starts)", paper: 1.0, note: "section 3.5",
           value: {table: hardwired_B.summary, column: success_rate}}
        - {quantity: "hard-wired: median deviation (region A)", paper: 2.857, unit: cm, note: "CI [1.429, 4.286]",
           value: {table: hardwired_A.summary, column: median_deviation_cm}}
        - {quantity: "model: median deviation (region A)", paper: 3.024, unit: cm, note: "CI [1.559, 7.143]",
           value: {table: model_A.summary, column: median_deviation_cm}}
        - {quantity: "U test p, hard-wired vs model (region A)", note: "the paper reports the medians only",
           value: {table: hardwired_vs_model, column: p_value}}
        - {quantity: "improved setup: omega model terms", paper: 49, note: "60 region-A training starts",
           value: {table: omega_model_plus.model, column: term, agg: count}}
        - {quantity: "improved setup: Spearman vs hard-wired omega (60 runs)", paper: 0.937,
           value: {table: imitation_plus.metrics, column: spearman}}
        - {quantity: "held-out region A (the selection rule), paper setup", note: "20 starts, seed 3",
           value: {table: select_A.summary, column: success_rate}}
        - {quantity: "held-out region A (the selection rule), improved setup", note: "20 starts, seed 3",
           value: {table: select_A_plus.summary, column: success_rate}}
        - {quantity: "improved setup, region A: success rate (20 starts)", paper: 1.0, note: "target 20/20",
           value: {table: model_A_plus.summary, column: success_rate}}
        - {quantity: "improved setup, region B: success rate (16 starts)", paper: 0.9375, note: "target >= 14/16",
           value: {table: model_B_plus.summary, column: success_rate}}
        - {quantity: "excited training: omega model terms", paper: 49, note: "issue 25: omega excitation, demonstrator labels",
           value: {table: omega_model_exc.model, column: term, agg: count}}
        - {quantity: "excited training: Spearman vs hard-wired omega (60 runs)", paper: 0.937,
           value: {table: imitation_exc.metrics, column: spearman}}
        - {quantity: "excited training, region A: success rate (20 starts)", paper: 1.0, note: "target 20/20",
           value: {table: model_A_exc.summary, column: success_rate}}
        - {quantity: "excited training, region B: success rate (16 starts)", paper: 0.9375, note: "target >= 14/16",
           value: {table: model_B_exc.summary, column: success_rate}}
        - {quantity: "domain check AUC for failure, paper setup (36 test starts)", note: "target >= 0.9",
           value: {table: domain_paper, column: auc, where: {source: all}}}
        - {quantity: "domain check AUC for failure, improved setup (36 test starts)", note: "target >= 0.9",
           value: {table: domain_plus, column: auc, where: {source: all}}}
        - {quantity: "domain check AUC for failure, excited training (36 test starts)", note: "target >= 0.9",
           value: {table: domain_exc, column: auc, where: {source: all}}}
        - {quantity: "region B, paper setup: share of steps outside the training domain", note: "mean over 16 starts",
           value: {table: model_B.summary, column: outside_share}}
        - {quantity: "region B, excited training: share of steps outside the training domain", note: "mean over 16 starts",
           value: {table: model_B_exc.summary, column: outside_share}}
      sections:
        - title: "Identified model (Table 1)"
          equations: [omega_model.model]
          tables: [omega_model.model, imitation.metrics]
          columns: {imitation.metrics: [output, mode, n, mae, rmse, r2, spearman, spearman_p]}
        - title: "Imitation of the hard-wired controller (section 3.4.1)"
          figures: [imitation.plot]
        - title: "Closed loop in region A (Figures 3 and 4)"
          tables: [hardwired_A.summary, model_A.summary, hardwired_vs_model]
          figures: [train_runs.plot, model_A.plot]
        - title: "Generalisation to region B (Figure 7)"
          tables: [hardwired_B.summary, model_B.summary]
          figures: [model_B.plot]
        - title: "The improved setup beside the paper's (issue 13)"
          text: >
            What changed: the training set, 60 region-A starts instead of 23 (everything else is the
            paper's: 11 sector means saturated at 4 m, degree 2, OPE with the BIC). Why: of the
            setups of bench/ablation_region_b.py it drives best from 20 held-out region-A starts
            (seed 3), the rule stated in configs/door_raw.yaml; the wider sample of region-A poses
            gives OPE the evidence for more terms. It does not make region B work: region B shows
            the door far away and far off-axis, poses that region-A runs never visit (at d > 1.5 m
            68% of region-B scans have a larger |alpha| than any training scan), and the paper's
            model turns away from the door on its first command in every failed region-B start.
            No setup of the ablation passes more than 6 of 16 region-B starts, and even a model
            also trained on 16 region-B runs (not admissible, evidence only) passes 5: the first,
            most off-axis commands decide, and a least-squares fit over whole runs weighs those
            few scans little. See docs/results.md.
          tables: [select_A.summary, select_A_plus.summary, model_A_plus.summary, model_B_plus.summary]
          equations: [omega_model_plus.model]
          figures: [model_B.plot, model_B_plus.plot, model_A_plus.plot]
        - title: "Designed excitation and the domain check (issue 25)"
          text: >
            What changed: the 60 region-A training runs are driven by the hard-wired law plus an omega
            excitation (band-limited Gaussian noise, 0.25 rad/s, 0 to 0.5 Hz, chosen by the rule in the
            config on the held-out region-A starts: select_exc lists the grid), and the label is the
            demonstrator's own command (/demonstrator/cmd_vel), so the model learns what the law says at
            the off-axis views the excited robot visited. Region A: 20 of 20 (target met). Region B: 5 of
            16, 9 short of the target of 14. The domain check says why: for the paper's setup
            every region-B start is outside the training domain at its first scan (score above 1; 86% of
            region-B steps outside), so the model extrapolates there; the improved setup's 60 starts put
            the region-B first scans at the domain's edge (scores 0.5 to 1.3, 10 of 16 above 1; 80% of
            steps outside). The excited training domain covers the region-B first scans (no start scores
            above 1; 22% of region-B steps outside), yet the model still misses the door from 11 of them:
            with the wider domain the failure is the model's fit, not extrapolation (one-step Spearman with the hard-wired omega on
            the 60 imitation runs falls to 0.74; a degree-3 model of the same data, tried and not kept,
            passes 20 of 20 and 6 of 16). The score (first scan's nearest-neighbour distance
            over the domain's 0.99 quantile) ranks region-B starts above region-A ones, so its AUC for
            failure over the 36 test starts is 0.80, 0.86 and 0.82 for the three setups (target 0.9);
            within region B it hardly separates failures from successes (0.57, 0.61, 0.65).
          tables: [select_exc, model_A_exc.summary, model_B_exc.summary, domain_paper, domain_plus, domain_exc,
                   model_B.episodes, model_B_exc.episodes]
          columns:
            model_B.episodes: [episode, outcome, domain_score, outside_share]
            model_B_exc.episodes: [episode, outcome, domain_score, outside_share]
          equations: [omega_model_exc.model]
          figures: [model_A_exc.plot, model_B_exc.plot]
