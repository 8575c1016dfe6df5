"""Built-in Scitos G5 2D simulator: door worlds, Hokuyo ray casting, unicycle robot, controllers, MCAP logs.

The library modules (world, laser, robot, controllers, episode, metrics,
mcap_log, plots) know nothing of the engine; ``stages.py`` adapts them as the
``scitos.simulate`` and ``scitos.compare`` stages, and ``plugin.py`` registers those.
"""
