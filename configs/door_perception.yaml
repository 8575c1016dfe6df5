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
    with: {criterion: bic, selection: {method: one_step}}

  # --- improved perception models (issue 13): a generic candidate library, free-run selection --
  # The rule, not the answer: every angle enters also through its sine and cosine, every
  # distance also through its inverse, and products of up to three factors are candidates
  # (286 terms); the one-step forward pass ranks them, and the structure is chosen by the
  # joint free-run error of d, alpha and beta over the training episodes (docs/identification.md).
  - id: perception_plus_terms
    uses: narmax.regressors
    inputs: [explore_features]
    with:
      inputs: [v, omega]
      input_lags: [1]
      output: [d, alpha, beta]
      output_lags: 1
      degree: 3
      functions: {sin_alpha: "sin(alpha)", cos_alpha: "cos(alpha)", sin_beta: "sin(beta)",
                  cos_beta: "cos(beta)", inv_d: "1/d"}
  - id: perception_plus
    uses: narmax.ope
    inputs: [perception_plus_terms]
    with: {criterion: bic, selection: {method: free_run, start: first_term, min_improvement: 0.01, folds: 2, refine: true}}

  # --- perception models from a designed experiment (issue 25) -------------------------------
  # The exploration runs above carry command noise of 0.15 rad/s, too little for omega's effect
  # to win on simulation error: perception_plus's alpha model has no omega and reproduces the
  # hard-wired loop instead. Here the exploration runs (the same 23 region-A starts, seed 11) are
  # driven by the hard-wired law plus a designed excitation, band-limited Gaussian noise on both
  # commands from its own seed, independent of the state; the candidates and the selection are
  # perception_plus's. Rule for the excitation, on training data only: a grid of omega standard
  # deviation {0.3, 0.45} rad/s (about a fifth and a third of omega_max; v: 0.05 m/s) x band
  # [0, 0.5] or [0, 1] Hz (the Nyquist rate is 2 Hz); each grid point's models drive the blind
  # controller (with blind_door_passed) from 20 held-out region-A starts (seed 5, neither a
  # training nor a test start); kept: the most held-out blind successes, then the smallest
  # joint free-run error on the exploration runs, then the smaller amplitude. Kept: 0.3 rad/s,
  # [0, 1] Hz (19 of 20 held out; the others 14, 13 and 12).
  - id: explore_grid
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: 11, plot: false,
           excitation: {kind: gaussian, seed: 31}}
    matrix: {excitation.amplitude: [[0.05, 0.3], [0.05, 0.45]], excitation.band: [[0.0, 0.5], [0.0, 1.0]]}
  - id: explore_grid_logs
    uses: ingest.mcap
    inputs: {files: explore_grid}
  - id: explore_grid_features
    uses: door.features
    inputs: [explore_grid_logs]
  - id: perception_grid_terms
    uses: narmax.regressors
    inputs: [explore_grid_features]
    with: &perception_exc_terms
      inputs: [v, omega]
      input_lags: [1]
      output: [d, alpha, beta]
      output_lags: 1
      degree: 3
      functions: {sin_alpha: "sin(alpha)", cos_alpha: "cos(alpha)", sin_beta: "sin(beta)",
                  cos_beta: "cos(beta)", inv_d: "1/d"}
  - id: perception_grid
    uses: narmax.ope
    inputs: [perception_grid_terms]
    with: &perception_exc_ope {criterion: bic, selection: {method: free_run, start: first_term, min_improvement: 0.01, folds: 2, refine: true}}
  - id: select_blind
    uses: scitos.simulate
    inputs: {models: [controller, perception_grid]}
    with: {scenario: door, region: A, episodes: 20, controller: blind, seed: 5, blind_door_passed: true,
           plot: false, log: false}
  - id: select_exc
    uses: scitos.domain_check
    inputs: {episodes: ["select_blind[*].episodes"]}
  # the grid point the rule keeps, as plain stages (same parameters and inputs: same cache entries)
  - id: explore_exc
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: 11, plot: false,
           excitation: {kind: gaussian, amplitude: [0.05, 0.3], band: [0.0, 1.0], seed: 31}}
  - id: explore_exc_logs
    uses: ingest.mcap
    inputs: {files: explore_exc}
  - id: explore_exc_features
    uses: door.features
    inputs: [explore_exc_logs]
  - id: perception_exc_terms
    uses: narmax.regressors
    inputs: [explore_exc_features]
    with: *perception_exc_terms
  - id: perception_exc
    uses: narmax.ope
    inputs: [perception_exc_terms]
    with: *perception_exc_ope

  # --- second pass (issue 25): the free-run targets in the rule too ---------------------------
  # The rule above never looks at a free run like the validation's, and its kept point misses
  # the Spearman targets (its d model has no v cos(alpha)). Here the rule applies all three of the
  # issue's targets to held-out training data: the grid's models drive the blind controller from
  # the 20 held-out starts of seed 5 (as above) and are free-run validated on hard-wired runs from
  # the same 20 starts (seed 5: neither a training, validation nor test start). Grid: exploration
  # episodes {23, 46} (more data for a 286-candidate library) x v standard deviation {0.05, 0.1}
  # m/s (a twelfth and a sixth of v_max: the d model needs v to vary for reasons of its own too)
  # x omega {0.3, 0.45} rad/s x band [0, 0.5] or [0, 1] Hz; the four 23-episode points with v 0.05
  # are the grid above (same cache entries). Kept: the grid point meeting the most of the three
  # targets on the held-out starts (blind >= 21/23 of them, i.e. 19 of 20; free-run Spearman
  # alpha >= 0.95, beta >= 0.90), then the most held-out blind successes, then the smallest joint
  # free-run error on the exploration runs, then fewer episodes and smaller amplitudes.
  # Blind runs here latch the past-door rule (blind_door_latched): once the predicted d has
  # reached 0 the door stays passed; unlatched, every held-out failure of the kept point was a
  # prediction past the door centre that came back to d > 0 and was steered on.
  # One point meets all three targets on the held-out starts (select2_blind_check,
  # select2_free_run): 46 episodes, v 0.1 m/s, omega 0.3 rad/s, [0, 0.5] Hz (blind 20 of 20,
  # Spearman 0.974 and 0.961): kept.
  - id: explore_grid2
    uses: scitos.simulate
    with: {scenario: door, region: A, controller: hardwired, seed: 11, plot: false,
           excitation: {kind: gaussian, seed: 31}}
    matrix: {episodes: [23, 46], excitation.amplitude: [[0.05, 0.3], [0.05, 0.45], [0.1, 0.3], [0.1, 0.45]],
             excitation.band: [[0.0, 0.5], [0.0, 1.0]]}
  - id: explore_grid2_logs
    uses: ingest.mcap
    inputs: {files: explore_grid2}
  - id: explore_grid2_features
    uses: door.features
    inputs: [explore_grid2_logs]
  - id: perception_grid2_terms
    uses: narmax.regressors
    inputs: [explore_grid2_features]
    with: *perception_exc_terms
  - id: perception_grid2
    uses: narmax.ope
    inputs: [perception_grid2_terms]
    with: *perception_exc_ope
  - id: select2_blind
    uses: scitos.simulate
    inputs: {models: [controller, perception_grid2]}
    with: {scenario: door, region: A, episodes: 20, controller: blind, seed: 5, blind_door_passed: true,
           blind_door_latched: true, plot: false, log: false}
  - id: select2_blind_check
    uses: scitos.domain_check
    inputs: {episodes: ["select2_blind[*].episodes"]}
  - id: select2_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 20, controller: hardwired, seed: 5, plot: false}
  - id: select2_logs
    uses: ingest.mcap
    inputs: {files: select2_runs}
  - id: select2_features
    uses: door.features
    inputs: [select2_logs]
  - id: select2_validate
    uses: narmax.validate
    inputs: {models: [perception_grid2], data: select2_features}
    with: {mode: free_run}
  - id: select2_free_run
    uses: narmax.compare
    inputs: {models: [perception_grid2], metrics: [select2_validate]}
  # the grid point the rule keeps, as plain stages (same parameters and inputs: same cache entries)
  - id: explore_exc2
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 46, controller: hardwired, seed: 11, plot: false,
           excitation: {kind: gaussian, amplitude: [0.1, 0.3], band: [0.0, 0.5], seed: 31}}
  - id: explore_exc2_logs
    uses: ingest.mcap
    inputs: {files: explore_exc2}
  - id: explore_exc2_features
    uses: door.features
    inputs: [explore_exc2_logs]
  - id: perception_exc2_terms
    uses: narmax.regressors
    inputs: [explore_exc2_features]
    with: *perception_exc_terms
  - id: perception_exc2
    uses: narmax.ope
    inputs: [perception_exc2_terms]
    with: *perception_exc_ope

  # --- the controller models (Table 2), identified from the same runs ------------------------
  - id: controller_terms
    uses: narmax.regressors
    inputs: [train_features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2}
  - id: controller
    uses: narmax.ope
    inputs: [controller_terms]
    with: {criterion: bic, selection: {method: one_step}}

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
  - id: validate_plus
    uses: narmax.validate
    inputs: {models: [perception_plus], data: check_features}
    with: {mode: free_run}
  - id: validate_exc
    uses: narmax.validate
    inputs: {models: [perception_exc], data: check_features}
    with: {mode: free_run}
  - id: validate_exc2
    uses: narmax.validate
    inputs: {models: [perception_exc2], data: check_features}
    with: {mode: free_run}

  # --- blind traversal (Figure 17) and the same starts with real perception ------------------
  - id: blind_runs
    uses: scitos.simulate
    inputs: {models: [controller, perception]}
    with: {scenario: door, region: A, episodes: 23, controller: blind, seed: 3}
  - id: blind_plus
    uses: scitos.simulate
    inputs: {models: [controller, perception_plus]}
    with: {scenario: door, region: A, episodes: 23, controller: blind, seed: 3, blind_door_passed: true}
  - id: blind_exc
    uses: scitos.simulate
    inputs: {models: [controller, perception_exc]}
    with: {scenario: door, region: A, episodes: 23, controller: blind, seed: 3, blind_door_passed: true}
  - id: blind_exc2
    uses: scitos.simulate
    inputs: {models: [controller, perception_exc2]}
    with: {scenario: door, region: A, episodes: 23, controller: blind, seed: 3, blind_door_passed: true,
           blind_door_latched: true}
  - id: domain_blind
    uses: scitos.domain_check
    inputs: {episodes: [blind_plus.episodes, blind_exc.episodes, blind_exc2.episodes]}
  - id: sighted_runs
    uses: scitos.simulate
    inputs: {models: [controller]}
    with: {scenario: door, region: A, episodes: 23, controller: model, seed: 3}
  - id: sighted_vs_blind
    uses: scitos.compare
    inputs: {a: sighted_runs.episodes, b: blind_runs.episodes}

  # --- the report -----------------------------------------------------------------------------
  - id: report
    uses: report.markdown
    inputs:
      tables: [perception.model, perception.aliases, validate.metrics, validate.plot, controller.model,
               blind_runs.summary, blind_runs.plot, sighted_runs.summary, sighted_vs_blind,
               perception_plus.model, validate_plus.metrics, validate_plus.plot, blind_plus.summary, blind_plus.plot,
               select_exc, perception_exc.model, validate_exc.metrics, validate_exc.plot, blind_exc.summary,
               blind_exc.plot, domain_blind, blind_exc.episodes, select2_blind_check, select2_free_run,
               perception_exc2.model, validate_exc2.metrics, validate_exc2.plot, blind_exc2.summary, blind_exc2.plot,
               blind_exc2.episodes]
    with:
      title: "Perception models and blind door traversal (Tables 5-6, Figures 16-17)"
      intro: >
        Reproduces section 4.3 of the paper in the built-in simulator: linear models of how d, alpha and
        beta change with the robot's actions, validated in free run (fed only the real commands, reset
        from real data at each episode start), then used in place of the laser after the first scan.
      compare:
        - {quantity: "d model: coefficient of d(k-1)", paper: 1.05, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: d, term: "d(k-1)"}}}
        - {quantity: "d model: coefficient of v(k-1)", paper: -2.25, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: d, term: "v(k-1)"}}}
        - {quantity: "alpha model: coefficient of alpha(k-1)", paper: 1.03, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: alpha, term: "alpha(k-1)"}}}
        - {quantity: "alpha model: coefficient of omega(k-1)", paper: 0.3, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: alpha, term: "omega(k-1)"}}}
        - {quantity: "beta model: coefficient of beta(k-1)", paper: 0.96, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: beta, term: "beta(k-1)"}}}
        - {quantity: "beta model: coefficient of alpha(k-1)", paper: -0.1, note: "Table 5",
           value: {table: perception.model, column: coefficient, where: {output: beta, term: "alpha(k-1)"}}}
        - {quantity: "free run: MAE of d", paper: 0.081, unit: m, note: "Table 6, +-0.010",
           value: {table: validate.metrics, column: mae, where: {output: d}}}
        - {quantity: "free run: MAE of alpha", paper: 0.095, unit: rad, note: "Table 6, +-0.003",
           value: {table: validate.metrics, column: mae, where: {output: alpha}}}
        - {quantity: "free run: MAE of beta", paper: 0.117, unit: rad, note: "Table 6, +-0.003",
           value: {table: validate.metrics, column: mae, where: {output: beta}}}
        - {quantity: "free run: Spearman of d", paper: 0.951, note: "Table 6",
           value: {table: validate.metrics, column: spearman, where: {output: d}}}
        - {quantity: "free run: Spearman of d, improved setup", paper: 0.951, note: "perception_plus; target -",
           value: {table: validate_plus.metrics, column: spearman, where: {output: d}}}
        - {quantity: "free run: Spearman of alpha", paper: 0.963, note: "Table 6",
           value: {table: validate.metrics, column: spearman, where: {output: alpha}}}
        - {quantity: "free run: Spearman of alpha, improved setup", paper: 0.963, note: "perception_plus; target 0.95",
           value: {table: validate_plus.metrics, column: spearman, where: {output: alpha}}}
        - {quantity: "free run: Spearman of beta", paper: 0.757, note: "Table 6",
           value: {table: validate.metrics, column: spearman, where: {output: beta}}}
        - {quantity: "free run: Spearman of beta, improved setup", paper: 0.757, note: "perception_plus; target 0.90",
           value: {table: validate_plus.metrics, column: spearman, where: {output: beta}}}
        - {quantity: "blind traversal: success rate", paper: 1.0, note: "Figure 17",
           value: {table: blind_runs.summary, column: success_rate}}
        - {quantity: "blind traversal: success rate, improved setup", paper: 1.0, note: "blind_plus; target 0.9",
           value: {table: blind_plus.summary, column: success_rate}}
        - {quantity: "free run: Spearman of alpha, designed experiment", paper: 0.963, note: "perception_exc; target 0.95",
           value: {table: validate_exc.metrics, column: spearman, where: {output: alpha}}}
        - {quantity: "free run: Spearman of beta, designed experiment", paper: 0.757, note: "perception_exc; target 0.90",
           value: {table: validate_exc.metrics, column: spearman, where: {output: beta}}}
        - {quantity: "blind traversal: success rate, designed experiment", paper: 1.0, note: "blind_exc; target 21/23",
           value: {table: blind_exc.summary, column: success_rate}}
        - {quantity: "free run: Spearman of alpha, designed experiment, second pass", paper: 0.963,
           note: "perception_exc2; target 0.95",
           value: {table: validate_exc2.metrics, column: spearman, where: {output: alpha}}}
        - {quantity: "free run: Spearman of beta, designed experiment, second pass", paper: 0.757,
           note: "perception_exc2; target 0.90",
           value: {table: validate_exc2.metrics, column: spearman, where: {output: beta}}}
        - {quantity: "blind traversal: success rate, designed experiment, second pass", paper: 1.0,
           note: "blind_exc2; target 21/23", value: {table: blind_exc2.summary, column: success_rate}}
        - {quantity: "blind, second pass: share of steps outside the training domain", note: "mean over 23 starts",
           value: {table: blind_exc2.summary, column: outside_share}}
        - {quantity: "blind, designed experiment: share of steps outside the training domain", note: "mean over 23 starts",
           value: {table: blind_exc.summary, column: outside_share}}
        - {quantity: "blind, improved setup: share of steps outside the training domain", note: "mean over 23 starts",
           value: {table: blind_plus.summary, column: outside_share}}
        - {quantity: "blind traversal: median deviation", paper: 5.456, unit: cm, note: "section 4.3.1",
           value: {table: blind_runs.summary, column: median_deviation_cm}}
        - {quantity: "same starts with the laser: median deviation", note: "sighted controller, same 23 starts",
           value: {table: sighted_runs.summary, column: median_deviation_cm}}
      sections:
        - title: "Perception models (Table 5)"
          text: >
            Learned from 23 hard-wired runs whose commands carry Gaussian noise (sigma 0.03 m/s, 0.15 rad/s):
            without it, v(k-1) and omega(k-1) are exact linear functions of d, alpha and beta at k-1 and
            OPE reports them as aliases (see the config's header).
          equations: [perception.model]
          tables: [perception.model, perception.aliases]
        - title: "Free-run validation (Table 6, Figure 16)"
          tables: [validate.metrics]
          figures: [validate.plot]
        - title: "Blind traversal (Figure 17)"
          equations: [controller.model]
          tables: [blind_runs.summary, sighted_runs.summary, sighted_vs_blind]
          figures: [blind_runs.plot]
        - title: "Improved perception models (issue 13)"
          text: >
            What changed: the candidates also hold the sine and cosine of every angle and the inverse of
            every distance, multiplied up to degree 3 (a generic library stated in the config, not the
            kinematics), and the structure is chosen by the joint free-run error of d, alpha and beta over the
            training episodes (selection: free_run) instead of the one-step criterion. Why: the motion the
            models must predict, alpha' = omega + v sin(alpha)/d, is not a polynomial in the logged signals,
            and one-step selection over a large library picks terms that predict one step well but diverge
            in free run. The exact kinematics integrated from the first scan reach Spearman 0.973 (alpha) and
            0.961 (beta) on these validation runs, 0.591 and 0.312 without v sin(alpha)/d
            (bench/evidence_unicycle.py). The blind traversal is a harder test than the free run: see
            docs/results.md ("Perception models and blind traversal") for why it still fails and the evidence.
          equations: [perception_plus.model]
          tables: [validate_plus.metrics]
          figures: [validate_plus.plot]
        - title: "Blind traversal with the improved models (Figure 17, improved setup)"
          text: >
            What changed besides the models: blind_door_passed. A predicted d <= 0 puts the robot at or past
            the door centre, where the polar features are singular (1/d); there the blind robot drives on
            straight, as the sighted one does when its laser loses the door, instead of steering on
            predictions that blow up. The paper's blind_runs keep steering to the end, as before.
          tables: [blind_plus.summary]
          figures: [blind_plus.plot]
        - title: "Perception models from a designed experiment (issue 25)"
          text: >
            What changed: the exploration runs carry a designed excitation instead of small command noise:
            band-limited Gaussian noise on both commands (0.05 m/s, 0.3 rad/s, 0 to 1 Hz, from its own
            seed, independent of the state), chosen by the rule in the config on 20 held-out blind
            region-A starts (seed 5; select_exc lists the grid); candidates and selection are
            perception_plus's. With omega varying for reasons of its own, the alpha model keeps the
            effect of the action: 0.236 omega(k-1) cos(beta) and 0.311 alpha v/d (the kinematics,
            alpha' = omega + v sin(alpha)/d, with dt = 0.25 s), and beta keeps -0.284 alpha v/d
            (kinematics -0.25 v sin(alpha)/d); perception_plus's alpha model had no omega and
            reproduced the hard-wired loop. Blind traversal: 21 of 23 (target 21: met), and the blind
            runs stay in the models' training domain (1.4% of steps outside, against 24% for blind_plus
            and 69% for the paper's blind_runs). Free run on the 20 fresh validation runs: Spearman
            alpha 0.941 (target 0.95: 0.009 short) and beta 0.830 (target 0.90: 0.07 short), MAE alpha
            0.100 and beta 0.114 rad (paper 0.095 and 0.117). The d model keeps no v cos(alpha) term
            (d 0.984): its error feeds beta. The grid point with the slower band (0 to 0.5 Hz)
            validates at 0.978 and 0.962 but passes 14 of 20 held-out blind starts: the rule puts blind
            use first, and no grid point met both targets.
          tables: [select_exc, perception_exc.model, validate_exc.metrics, blind_exc.summary, domain_blind, blind_exc.episodes]
          columns:
            blind_exc.episodes: [episode, outcome, domain_score, outside_share]
          equations: [perception_exc.model]
          figures: [validate_exc.plot, blind_exc.plot]
        - title: "Perception models from a designed experiment, second pass (issue 25)"
          text: >
            What changed: the rule. It now applies all three targets to held-out training data, the
            20 blind starts of seed 5 and hard-wired runs from the same starts for the free run, over a
            grid that adds 46 exploration episodes and a v excitation of 0.1 m/s (the config states it;
            select2_blind_check and select2_free_run are its inputs). No grid point meets all three on the
            held-out starts but one: 46 episodes, 0.1 m/s and 0.3 rad/s, 0 to 0.5 Hz (20 of 20 held-out
            blind starts, Spearman 0.974 and 0.961 there), kept. Blind runs latch the past-door rule
            (blind_door_latched): once the predicted d has reached 0 the door stays passed, instead of
            steering again on predictions past the singularity that return to d > 0. Its models have the
            kinematics' structure with coefficients near dt = 0.25 s: d keeps -0.254 v cos(alpha), alpha
            0.238 v sin(alpha)/d and 0.255 omega cos(beta), beta -0.263 v sin(alpha)/d, besides small
            terms (two of them in 1/d^2). Free run on the 20 fresh validation runs: Spearman alpha and
            beta meet their targets (see the comparison above), but one of the 20 episodes diverges
            near the door (r2 and MAE of beta are that episode's). Blind: 22 of 23 (target 21: met; 18
            without the latch). Its steps outside the models' training domain are nearly all after the
            predicted door passage (8.6% of the steps before it, 99.6% after), where the robot drives
            on straight; the one failure diverges before the door from a start inside the domain. docs/results.md has the whole grid, on the held-out and on the test
            starts.
          tables: [select2_blind_check, perception_exc2.model, validate_exc2.metrics, blind_exc2.summary,
                   blind_exc2.episodes]
          columns:
            blind_exc2.episodes: [episode, outcome, domain_score, outside_share]
          equations: [perception_exc2.model]
          figures: [validate_exc2.plot, blind_exc2.plot]
