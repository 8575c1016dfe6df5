"""Identification: ``identify(data, spec) -> Identified``, one module per strategy behind one protocol.

* ``protocol`` -- the interface: ``choose(data, spec, map_fn) -> Chosen``;
* ``one_step`` -- the stopping rule's choice on the one-step forward path;
* ``noise_model`` -- NARMAX: noise terms by extended least squares, alternating with selection,
  then guarded (invertible, no worse than NARX in a free run);
* ``simulation_search`` -- the one-step choice refined by the joint free-run error;
* ``held_out`` -- the candidate that simulates best on data held out from its fit;
* ``held_out_paired`` -- ``narmax.ope``'s default: the one-step choice unless a candidate beats it
  clearly on repeated held-out time blocks (a paired comparison, issue 33);
* ``structure`` -- the structure mode: iterative OFR, sizes by the extended BIC (issue 33);
* ``estimators`` -- least squares or instrumental variables for the chosen terms;
* ``identify`` -- the entry point: strategy, estimator, bootstrap, data checks;
* ``results`` -- an identification as models, shared metadata, path and aliases.

The values it takes and gives (``IdentSpec``, the strategies, ``CandidateTable``,
``Identified``) are in ``plugins.narmax.types``. This layer sits above ``selection``,
``validation``, ``estimation``, ``simulation`` and ``basis`` and imports only from them
(docs/design.md).
"""

from plugins.narmax.identification.identify import identify

__all__ = ["identify"]
