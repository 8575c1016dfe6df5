# The paper's section 4 (Tables 2-4, Figures 10, 13-15), in simulation.
#
#   hard-wired runs -> MCAP -> door features (d, alpha, beta) -> OPE for v and omega (Table 2)
#   -> validation and closed loop (Figure 10) -> Lyapunov check and choice of K (Tables 3-4)
#   -> optimised controller from 32 starts and through the 0.70/0.80 m openings (Figures 14, 15)
#   -> Mann-Whitney U tests between controllers -> report
name: door_simplified
description: Simplified door-traversal controllers from (d, alpha, beta), their stability and optimisation.
vars:
  seed: 1
stages:
  # --- training data: the hard-wired controller from 23 region-A starts (Figure 3) -------------
  - id: train_runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 23, controller: hardwired, seed: "${seed}"}
  - id: train_logs
    uses: ingest.mcap
    inputs: {files: train_runs}
  - id: train_features
    uses: door.features
    inputs: [train_logs]

  # --- identification: v and omega from (d, alpha, beta), no lags, degree 2 (Table 2) ----------
  - id: terms
    uses: narmax.regressors
    inputs: [train_features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2}
  - id: controller
    uses: narmax.ope
    inputs: [terms]
    with: {criterion: bic, selection: {method: one_step}}

  # --- validation on 20 fresh hard-wired runs: does the model imitate the controller? ---------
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
    inputs: {models: [controller], data: check_features}
    with: {mode: one_step}

  # --- the identified models drive the robot from 23 starts (Figure 10) -----------------------
  - id: model_runs
    uses: scitos.simulate
    inputs: {models: [controller]}
    with: {scenario: door, region: A, episodes: 23, controller: model, seed: 3}

  # --- Lyapunov analysis (section 4.2): the paper's plant and V, then the exact kinematics -----
  - id: lyapunov_paper
    uses: stability.lyapunov
    inputs: {models: [controller]}
    with: {plant: paper, candidate: paper, restructure: paper, sweep: {K: [0.5, 20, 0.5]}}
  - id: lyapunov_paper_tol
    uses: stability.lyapunov
    inputs: {models: [controller]}
    with: {plant: paper, candidate: paper, restructure: paper, tol: 0.01, sweep: {K: [0.5, 20, 0.5]},
           certify: false, simulate: false}
  - id: lyapunov_exact
    uses: stability.lyapunov
    inputs: {models: [controller]}
    with: {plant: unicycle, candidate: linearised, restructure: paper, select: smallest_certified,
           sweep: {K: [0.5, 20, 0.5]}}
  - id: paper_k
    uses: stability.lyapunov
    inputs: {models: [controller]}
    with: {plant: unicycle, candidate: linearised, restructure: paper, sweep: {K: {values: [10]}},
           search: false, simulate: false, plot: false}

  # --- the optimised controller (Table 4) in closed loop (Figures 14, 15) ---------------------
  - id: optimised_runs
    uses: scitos.simulate
    inputs: {models: [lyapunov_exact.model]}
    with: {scenario: door, region: A, episodes: 32, controller: model, v_equilibrium: 0.1, seed: 4}
  - id: paper_k_runs
    uses: scitos.simulate
    inputs: {models: [paper_k.model]}
    with: {scenario: door, region: A, episodes: 32, controller: model, v_equilibrium: 0.1, seed: 4}
  - id: two_doors
    uses: scitos.simulate
    inputs: {models: [lyapunov_exact.model]}
    with: {scenario: two_doors, region: A, episodes: 20, controller: model, v_equilibrium: 0.1, seed: 5}

  # --- are the optimised runs more central? (Mann-Whitney U) ----------------------------------
  - id: identified_vs_optimised
    uses: scitos.compare
    inputs: {a: model_runs.episodes, b: optimised_runs.episodes}
  - id: paper_k_vs_optimised
    uses: scitos.compare
    inputs: {a: paper_k_runs.episodes, b: optimised_runs.episodes}

  # --- the report: our figures beside the paper's -------------------------------------------
  - id: report
    uses: report.markdown
    inputs:
      tables: [controller.model, validate.metrics, train_runs.summary, train_runs.plot, model_runs.summary,
               model_runs.plot, lyapunov_paper.selection, lyapunov_paper.sweep, lyapunov_paper.plot,
               lyapunov_paper_tol.selection, lyapunov_exact.selection, lyapunov_exact.sweep,
               lyapunov_exact.derivation, lyapunov_exact.plot, lyapunov_exact.model, optimised_runs.summary,
               optimised_runs.plot, paper_k_runs.summary, two_doors.summary, two_doors.plot,
               identified_vs_optimised, paper_k_vs_optimised, validate.plot]
    with:
      title: "Door traversal from (d, alpha, beta): identification, stability, optimisation"
      intro: >
        Reproduces section 4 of the paper in the built-in Scitos G5 simulator: the hard-wired controller
        drives 23 runs from region A, its logs are read back from MCAP, the door features (d, alpha, beta)
        are extracted from each scan, and Orthogonal Parameter Estimation identifies v and omega (Table 2).
        A Lyapunov analysis then restructures v as d/K and chooses K (Tables 3-4), first on the paper's own
        plant and candidate V, then on the exact unicycle kinematics with a certified candidate. Nothing
        here is tuned to match the paper; where our figures differ, the table says so.
      compare:
        - {quantity: "v model: number of terms", paper: 2, note: "Table 2",
           value: {table: controller.model, column: term, where: {output: v}, agg: count}}
        - {quantity: "v model: coefficient of d", paper: 0.025, note: "Table 2: d/40",
           value: {table: controller.model, column: coefficient, where: {output: v, term: "d(k)"}}}
        - {quantity: "v model: constant", paper: 0.1, note: "Table 2: 1/10",
           value: {table: controller.model, column: coefficient, where: {output: v, term: "1"}}}
        - {quantity: "omega model: number of terms", paper: 2, note: "Table 2",
           value: {table: controller.model, column: term, where: {output: omega}, agg: count}}
        - {quantity: "omega model: coefficient of beta", paper: 0.5, note: "Table 2: beta/2",
           value: {table: controller.model, column: coefficient, where: {output: omega, term: "beta(k)"}}}
        - {quantity: "omega model: coefficient of alpha", paper: -0.25, note: "Table 2: -alpha/4",
           value: {table: controller.model, column: coefficient, where: {output: omega, term: "alpha(k)"}}}
        - {quantity: "Spearman, v model vs hard-wired (20 fresh runs)", paper: 1.0, note: "section 4.1.3",
           value: {table: validate.metrics, column: spearman, where: {output: v}}}
        - {quantity: "Spearman, omega model vs hard-wired (20 fresh runs)", paper: 1.0, note: "section 4.1.3",
           value: {table: validate.metrics, column: spearman, where: {output: omega}}}
        - {quantity: "hard-wired controller: success rate (23 starts)", paper: 1.0, note: "Figure 3",
           value: {table: train_runs.summary, column: success_rate}}
        - {quantity: "Table 2 models: success rate (23 starts)", paper: 1.0, note: "Figure 10",
           value: {table: model_runs.summary, column: success_rate}}
        - {quantity: "Table 2 models: median deviation at the door", paper: 3.284, unit: cm,
           note: "section 4.2, CI [1.635, 4.475]", value: {table: model_runs.summary, column: median_deviation_cm}}
        - {quantity: "K chosen on the paper's plant and V, tol = 0", paper: 10, note: "section 4.2.1; see the reading below",
           value: {table: lyapunov_paper.selection, column: chosen}}
        - {quantity: "K chosen on the paper's plant and V, tol = 0.01", paper: 10, note: "an absolute tolerance",
           value: {table: lyapunov_paper_tol.selection, column: chosen}}
        - {quantity: "smallest certified K, exact unicycle, linearised V", paper: 10, note: "our Table 4 uses this K",
           value: {table: lyapunov_exact.selection, column: chosen}}
        - {quantity: "optimised controller: success rate (32 starts)", paper: 1.0, note: "Figure 14",
           value: {table: optimised_runs.summary, column: success_rate}}
        - {quantity: "optimised controller: median deviation", paper: 1.254, unit: cm,
           note: "section 4.2.2, CI [0.567, 1.345]", value: {table: optimised_runs.summary, column: median_deviation_cm}}
        - {quantity: "paper's K = 10 (v = d/10): median deviation", paper: 1.254, unit: cm, note: "same 32 starts",
           value: {table: paper_k_runs.summary, column: median_deviation_cm}}
        - {quantity: "0.70 m opening: median deviation", paper: 1.389, unit: cm, note: "Figure 15, CI [0.455, 1.548]",
           value: {table: two_doors.summary, column: median_deviation_cm, where: {door: 0}}}
        - {quantity: "0.80 m opening: median deviation", paper: 1.456, unit: cm, note: "Figure 15, CI [0.300, 1.889]",
           value: {table: two_doors.summary, column: median_deviation_cm, where: {door: 1}}}
        - {quantity: "two openings: success rate", paper: 1.0, note: "Figure 15",
           value: {table: two_doors.summary, column: success_rate, where: {door: 1}}}
        - {quantity: "U test p, Table 2 models vs optimised", paper: "< 0.05", note: "section 4.2.2",
           value: {table: identified_vs_optimised, column: p_value}}
        - {quantity: "U test p, K = 10 vs our K", note: "does the certified K differ from the paper's?",
           value: {table: paper_k_vs_optimised, column: p_value}}
      sections:
        - title: "Identified controller (Table 2)"
          text: "OPE with the BIC over the 10 degree-2 candidates of (d, alpha, beta), from the 23 hard-wired runs."
          equations: [controller.model]
          tables: [controller.model, validate.metrics]
          columns: {validate.metrics: [output, mode, n, mae, rmse, r2, spearman, spearman_p]}
        - title: "Closed loop with the identified models (Figures 3 and 10)"
          tables: [train_runs.summary, model_runs.summary]
          figures: [train_runs.plot, model_runs.plot]
        - title: "Stability on the paper's plant and V (section 4.2.1)"
          text: "The sweep's reading, in the stage's own words:"
          tables: [lyapunov_paper.selection, lyapunov_paper_tol.selection, lyapunov_paper.sweep]
          columns: {lyapunov_paper.sweep: [K, points, violations, fraction, max_vdot, worst_d, worst_alpha, worst_beta, status]}
          figures: [lyapunov_paper.plot]
        - title: "Stability on the exact unicycle kinematics"
          tables: [lyapunov_exact.selection, lyapunov_exact.sweep]
          columns: {lyapunov_exact.sweep: [K, points, violations, fraction, max_vdot, status]}
          equations: [lyapunov_exact.model]
          figures: [lyapunov_exact.plot]
        - title: "The optimised controller (Table 4, Figures 14 and 15)"
          tables: [optimised_runs.summary, paper_k_runs.summary, two_doors.summary, identified_vs_optimised,
                   paper_k_vs_optimised]
          figures: [optimised_runs.plot, two_doors.plot]
        - title: "Validation curves"
          figures: [validate.plot]
