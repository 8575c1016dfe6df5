"""Structure selection: which candidate terms enter the model.

``frols`` is the forward pass (FROLS/ERR) on any factor with the data's inner products;
``select`` one output's selection in named steps (``select_model``); ``outputs`` one selection
per output from an R factor (``select_from_r``) or a candidate table (``select_from_table``);
``criteria`` the stopping rules (information criteria over the forward path); ``pruning`` the
backward elimination; ``scaling`` the exact column scaling. ``free_run_scorer`` scores structures
by the joint free-run error (``FreeRunScorer``); ``greedy_search`` (from each output's first path
term) and ``add_prune_search`` (from a given model, which cannot collapse) search on it;
``held_out`` holds the folds (episodes or time blocks) and the saturated held-out scores;
``choice`` the candidate generators and the one-standard-error rule of the held-out choice;
``bootstrap`` per-term inclusion frequency and coefficient intervals. The strategies that run
them are in ``identification/``.
"""
