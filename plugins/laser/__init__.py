"""Laser processing: coarse coding into sectors, door jamb detection (d, alpha, beta), figures of scans with their doors.

A map of the package:

* ``coarse`` -- coarse coding of a scan into sectors (``CoarseCoding``); published.
* ``coding_params`` -- the sector-coding parameters shared by the stages that code scans; published.
* ``door`` -- door jamb detection and the features (d, alpha, beta) of a scan; published.
* ``door_checks``, ``batch``, ``scans`` -- the stages' checks and table handling.
* ``door_plot`` -- figures of scans with their doors.

``stages.py`` adapts them as `laser.coarse_code`, `door.features` and `door.plot`; ``plugin.py``
registers those.
Other plugins import only the modules in :data:`PUBLISHED` (the simulator codes its scans and
finds its doors with them; ``tests/plugins/test_plugin_imports.py`` checks it).
"""

PUBLISHED = (
    "plugins.laser.coarse",  # CoarseCoding: a scan as sector values
    "plugins.laser.coding_params",  # SectorCodingParams: the coding's parameters, as the stages take them
    "plugins.laser.door",  # detect_doors, ground_truth_features: the door features of a scan
)
