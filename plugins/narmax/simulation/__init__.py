"""Simulation of identified models: one-step-ahead, k-step-ahead and free-run prediction.

``prediction`` runs a set of (possibly coupled) models over episodes, with candidate
functions and fixed loop models: one step ahead, k steps ahead and in free run.
"""
