"""Ingest robot log archives: ROS 2 MCAP bags and CSV files, one row per laser scan."""
