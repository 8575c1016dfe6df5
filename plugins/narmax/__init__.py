"""NARMAX identification: candidate terms, structure selection, estimation, simulation, validation.

A map of the package (each sub-package's ``__init__`` describes its modules):

* ``terms`` -- the term grammar (``y(k-1)*u(k-2)``, ``e(k-1)``); published.
* ``model`` -- the model type, its table schema, reading, writing and equations; published.
* ``export`` -- a model in export formats (Python, C, JSON, ...), with its sample time
  (``sample_time``).
* ``basis/`` -- candidate terms: polynomial products and lags (``regressors``), candidate
  functions (``functions``), per-output candidates (``exclusion``).
* ``selection/`` -- FROLS/ERR forward pass (``frols``), stopping rules (``criteria``),
  backward pruning (``pruning``), simulation-error search (``simulation_error``), and their
  orchestration (``ope``).
* ``estimation/`` -- least squares (``least_squares``), TSQR (``tsqr``, ``r_factor``,
  ``tsqr_scan``, ``fused``), candidate columns (``columns``), NARMAX noise models
  (``extended_least_squares``).
* ``simulation/`` -- one-step, k-step and free-run prediction (``free_run``).
* ``validation/`` -- ``validate``, ``metrics``, ``residual_correlation``, ``plot``, ``compare``.
* ``analysis/`` -- a response model around an operating point: poles, gains, step response
  (``narmax.analyze``).

Library modules are plain numpy/polars code (no ``pipeline``, no pluggy). ``stages.py``
adapts them as the stages `narmax.regressors`, `narmax.ope`, `narmax.identify`,
`narmax.validate` and `narmax.compare`, and ``plugin.py`` registers those.

Other plugins import only the modules in :data:`PUBLISHED` (checked by
``tests/plugins/test_plugin_imports.py``); everything else may move between releases.
"""

PUBLISHED = (
    "plugins.narmax.terms",  # the term grammar
    "plugins.narmax.model",  # the model table <-> Model, equations
    "plugins.narmax.basis.functions",  # candidate functions (the simulator's controllers evaluate them)
    "plugins.narmax.export",  # a model in export formats
    "plugins.narmax.validation.domain",  # a model's training domain (the simulator checks its inputs against it)
    "plugins.narmax.validation.training_record",  # domain_of(model): the domain a model recorded
)
