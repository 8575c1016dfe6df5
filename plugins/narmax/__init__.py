"""NARMAX identification: candidate terms, structure selection, estimation, simulation, validation.

A map of the package (each sub-package's ``__init__`` describes its modules):

* ``terms`` -- the term grammar (``y(k-1)*u(k-2)``, ``e(k-1)``); published.
* ``model`` -- the model type, its table schema, reading, writing and equations; published.
* ``export`` -- a model in export formats (Python, C, JSON, ...), with its sample time
  (``sample_time``).
* ``types`` -- the frozen values that travel between the layers: rules, selections, noise
  settings, strategies, estimators, the identification spec and its result.
* ``api`` -- :class:`NARX`: fit/predict on arrays (scikit-learn conventions), through ``identification``.
* ``identification/`` -- ``identify(data, spec) -> Identified``; one module per strategy (one-step,
  noise model, simulation search, held-out choice) behind one protocol, the estimators, the results.
* ``selection/`` -- FROLS/ERR forward pass (``frols``), one output's selection (``select``), every
  output's (``outputs``), stopping rules (``criteria``), pruning, the free-run scorer and the
  searches built on it, held-out folds and scores, the held-out candidates (``choice``), bootstrap.
* ``validation/`` -- ``validate``, ``metrics``, ``residual_correlation``, ``plot``, ``compare``, ...
* ``estimation/`` -- least squares (``least_squares``), TSQR (``tsqr``, ``r_factor``,
  ``tsqr_scan``, ``fused``), candidate columns (``columns``), NARMAX noise columns and ELS
  (``extended_least_squares``, ``noise_guard``), instrumental variables, multiple shooting.
* ``simulation/`` -- one-step, k-step and free-run prediction (``prediction``).
* ``basis/`` -- candidate terms: polynomial products and lags (``regressors``), candidate
  functions (``functions``), per-output candidates (``exclusion``).
* ``analysis/`` -- a response model around an operating point: poles, gains, step response
  (``narmax.analyze``).

The layers import only downward, in the order listed from ``identification`` to ``basis``
(docs/design.md; ``tests/pipeline/test_import_cycles.py`` checks it).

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


def __getattr__(name: str):
    """``plugins.narmax.NARX``, imported on first use (loading the plugin does not import the identification code)."""
    if name == "NARX":
        from plugins.narmax.api import NARX

        return NARX
    raise AttributeError(f"module 'plugins.narmax' has no attribute {name!r}")
