name: smoothed
plugins: [smooth_plugin.py]        # a path, relative to this file; or a dotted module name
stages:
  - id: runs
    uses: scitos.simulate
    with: {episodes: 3, seed: 1, plot: false}
  - id: logs
    uses: ingest.mcap
    inputs: [runs]
  - id: features
    uses: door.features
    inputs: [logs]
  - id: smooth_d
    uses: my.smooth
    inputs: [features]
    with: {column: d, window: 4}
