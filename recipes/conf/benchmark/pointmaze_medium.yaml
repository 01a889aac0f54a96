# PointMaze medium (maze map: torchrl_egrpo.envs.mazes.MAZE_MAPS["medium"]).
name: pointmaze_medium
family: pointmaze
maze: medium
dataset_name: ${benchmark.maze}-${dataset.variant}   # the dataset id's name part
maze_map: null              # set a list of rows (1 wall, 0 free) to use any other map
env_id: PointMaze_Medium-v3     # gymnasium-robotics id; the map above replaces its maze_map
episode_length: 600          # dataset episode length (Minari/D4RL pointmaze convention)
goal_threshold: 0.5         # success radius in goal space: r(s, g) = 0 within it, -1 outside (paper App. A.3)
subgoal_steps: 25           # k (paper App. B: 25 on the mazes other than ultra)
# V and pi_h see the position (x, y) only. With the full state, V's ranking of random pairs stalls
# at Spearman ~0.75 (the ball's 4 m/s velocity dominates it); on positions it reaches 0.93-0.96
# in 4-6k updates (BENCHMARKS.md). null gives them the whole 4-d state.
offline_obs_dims: [0, 1]
cpu_online_env_steps: 20000  # the cpu preset's online budget here (default 200000): ~12 min on 2 cores
cpu_pretrain_updates: ${egrpo_for_map:cpu_pretrain_updates,20000,${benchmark.name},${benchmark.maze_map}}   # the cpu preset's offline updates (preset default 20000)
subgoal_mode: ${egrpo_for_map:subgoal_mode,abs,${benchmark.name},${benchmark.maze_map}}   # pi_h's subgoal mode (abs | diff)
cpu_value_gamma: ${egrpo_for_map:cpu_value_gamma,0.99,${benchmark.name},${benchmark.maze_map}}   # V's discount at the cpu preset (paper 0.99)
# On a custom map (maze_map set) the two above are scaled to its size instead of this map's values
# (torchrl_egrpo.envs.mazes.scaled_offline_defaults: ~165 D^2 updates for a diameter of D cells, diff from D = 15).
