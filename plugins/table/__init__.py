"""Generic table stages (resampling), knowing nothing of robots."""
