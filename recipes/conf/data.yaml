# egrpo-data: generate (or inspect) an observation dataset in the local Minari store.
#   egrpo-data benchmark=pointmaze_medium preset=cpu dataset.variant=play seed=1
defaults:
  - benchmark: pointmaze_umaze
  - preset: cpu
  - _self_

seed: 0
dataset:
  variant: diverse            # PointMaze: play (goals from a fixed cell set) | diverse (any free cell)
  num_steps: ${preset.dataset_steps}
  # Presets other than `paper` tag the id so a small dataset never stands in for a paper-size one.
  id: egrpo/${benchmark.family}/${benchmark.dataset_name}${preset.dataset_suffix}-v${oc.select:benchmark.dataset_version,0}
  overwrite: false            # regenerate even if the id exists
  # Robustness study (paper Sec. 5.4): applied when the data is loaded, never written back.
  corruption:
    fraction: null            # keep this fraction of trajectories, e.g. 0.1
    remove_region: null       # begin | medium | goal (thirds of the eval start->goal path)
    segments: null            # cut every trajectory into n pieces, e.g. 2, 3, 4
generator:                    # PointMaze: the D4RL maze2d controller (the paper's maze data, Sec. 5 and App. D); Fetch: benchmark.generator
  p_gain: 10.0
  d_gain: -1.0
  action_noise: 0.5
  waypoint_jitter: 0.2
plot: true                    # write dataset.png (states, reached goals, eval task) to the run dir
progress: true

hydra:
  run:
    dir: runs/data/${egrpo_run_benchmark:${benchmark.name},${oc.select:benchmark.maze,null},${oc.select:benchmark.maze_map,null}}-${dataset.variant}-${preset.name}/${now:%Y-%m-%d_%H-%M-%S}   # a map of its own: named after it
  job:
    chdir: false
