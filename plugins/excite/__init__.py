"""Built-in plugin: ``excite.design``, a designed command sequence (PRBS, multisine, Gaussian) for a real robot."""
