"""Validation of identified models on data.

``validate`` runs one-step and free-run prediction and collects the results; ``metrics``
computes MAE+-SE, RMSE, RRSE, R^2 and Spearman; ``residual_correlation`` Billings'
residual correlation tests; ``plot`` the validation figure; ``compare`` sets the
models of a sweep side by side with their metrics; ``overlap`` records the rows a model was
trained on and finds validation rows among them; ``meaning`` says when a result means
nothing (r² < 0, a free run far outside the training range); ``domain`` and
``training_record`` record a model's training domain and measure where new data leave it;
``closed_loop`` measures how much of each input the past outputs explain beyond its own past
(feedback, a Granger test), and ``feedback`` runs that test on a candidate table.
"""
