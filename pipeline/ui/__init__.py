"""``pipe ui``: a read-only local web view of pipelines, stages, cached outputs, runs and reports."""
