# PointMaze ultra (maze map: torchrl_egrpo.envs.mazes.MAZE_MAPS["ultra"]).
name: pointmaze_ultra
family: pointmaze
maze: ultra
dataset_name: ${benchmark.maze}-${dataset.variant}   # the dataset id's name part
maze_map: null              # set a list of rows (1 wall, 0 free) to use any other map
env_id: PointMaze_Large-v3     # gymnasium-robotics id; the map above replaces its maze_map
episode_length: 1000          # dataset episode length (Minari/D4RL pointmaze convention)
goal_threshold: 0.5         # success radius in goal space: r(s, g) = 0 within it, -1 outside (paper App. A.3)
subgoal_steps: 50           # k (paper App. B: 50 on AntMaze-Ultra, whose map this is)
# V and pi_h see the position (x, y) only. With the full state, V's ranking of random pairs stalls
# at Spearman ~0.75 (the ball's 4 m/s velocity dominates it); on positions it reaches 0.93-0.96
# in 4-6k updates (BENCHMARKS.md). null gives them the whole 4-d state.
offline_obs_dims: [0, 1]
cpu_online_env_steps: 30000  # the cpu preset's online budget here (default 200000), as on large
cpu_pretrain_updates: ${egrpo_for_map:cpu_pretrain_updates,20000,${benchmark.name},${benchmark.maze_map}}   # the cpu preset's offline updates (preset default 20000)
subgoal_mode: ${egrpo_for_map:subgoal_mode,diff,${benchmark.name},${benchmark.maze_map}}   # pi_h's subgoal mode (abs | diff)
cpu_value_gamma: ${egrpo_for_map:cpu_value_gamma,0.999,${benchmark.name},${benchmark.maze_map}}   # V's discount at the cpu preset (paper 0.99)
cpu_policy_lr: ${egrpo_for_map:cpu_policy_lr,1.0e-3,${benchmark.name},${benchmark.maze_map}}   # pi_h's learning rate at the cpu preset (paper 3e-4)
# ultra: diff, 0.999 and pi_h's lr 1e-3 at 20k updates (BENCHMARKS.md, "Offline stage at long horizons"): subgoals
# closer 73.8% against 65.3% for abs / 0.99 / 3e-4, reachable 70.0% against 53.8%; online (3 seeds, 30k env steps)
# 0.63 final success against 0.53, as much as an 80k-update stage gave.
# On a custom map (maze_map set) the settings above are scaled to its size instead of this map's values
# (torchrl_egrpo.envs.mazes.scaled_offline_defaults: ~165 D^2 updates for a diameter of D cells, diff from D = 15).
