"""Run reports: Markdown with figures, model equations and our numbers beside the paper's."""
