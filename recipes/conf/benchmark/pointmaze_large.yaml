# PointMaze large (maze map: torchrl_egrpo.envs.mazes.MAZE_MAPS["large"]).
name: pointmaze_large
family: pointmaze
maze: large
dataset_name: ${benchmark.maze}-${dataset.variant}   # the dataset id's name part
maze_map: null              # set a list of rows (1 wall, 0 free) to use any other map
env_id: PointMaze_Large-v3     # gymnasium-robotics id; the map above replaces its maze_map
episode_length: 800          # dataset episode length (Minari/D4RL pointmaze convention)
goal_threshold: 0.5         # success radius in goal space: r(s, g) = 0 within it, -1 outside (paper App. A.3)
subgoal_steps: 25           # k (paper App. B: 25 on the mazes other than ultra)
# V and pi_h see the position (x, y) only. With the full state, V's ranking of random pairs stalls
# at Spearman ~0.75 (the ball's 4 m/s velocity dominates it); on positions it reaches 0.93-0.96
# in 4-6k updates (BENCHMARKS.md). null gives them the whole 4-d state.
offline_obs_dims: [0, 1]
cpu_online_env_steps: 30000  # the cpu preset's online budget here (default 200000): ~18 min on 2 cores
# pi_h on large: subgoals as offsets from the achieved goal (the official maze2d setting) and 120k
# offline updates at the cpu preset (about an hour on 2 cores). Measured on seed 0 (BENCHMARKS.md), gamma 0.99:
# abs / 20k: subgoals closer 82.0%, free 87.9%; diff / 20k: 86.6%, 92.7%; diff / 40k: 89.1%, 94.5%;
# diff / 60k: 91.3%, 95.7% (targets 90% / 95%).
subgoal_mode: ${egrpo_for_map:subgoal_mode,diff,${benchmark.name},${benchmark.maze_map}}
# V's discount at the cpu preset: 0.999, not the paper's 0.99 (value.gamma=0.99 restores it). Far from the goal a
# 0.99 value flattens (-V saturates near 100 beyond ~10 m) and pi_h's subgoals there with it. Measured
# (BENCHMARKS.md, offline stage at long horizons): at 60k updates, subgoals closer 93.2% / reachable 91.9%
# (0.99: 91.3% closer), at 120k 95.1% / 93.6% with every distance bin at 91% or more closer; online at 30k env
# steps over 5 seeds, final success 0.76 [0.72, 0.80] on the 60k stage (0.99: 0.50, 3 seeds) and more on the 120k
# stage (BENCHMARKS.md, "PointMaze large, 5 seeds").
cpu_value_gamma: ${egrpo_for_map:cpu_value_gamma,0.999,${benchmark.name},${benchmark.maze_map}}
cpu_pretrain_updates: ${egrpo_for_map:cpu_pretrain_updates,120000,${benchmark.name},${benchmark.maze_map}}
# On a custom map (maze_map set) the two above are scaled to its size instead of this map's values
# (torchrl_egrpo.envs.mazes.scaled_offline_defaults: ~165 D^2 updates for a diameter of D cells, diff from D = 15).
