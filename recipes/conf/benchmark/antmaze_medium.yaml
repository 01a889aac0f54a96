# AntMaze medium (gymnasium-robotics AntMaze_Medium-v5; torchrl_egrpo/envs/antmaze.py): the ant of
# egrpo-ant-controller in 4 m maze cells, evaluated at D4RL's goal, success within 0.5.
name: antmaze_medium
family: antmaze
maze: medium
dataset_name: ${benchmark.maze}-${dataset.variant}   # the dataset id's name part
dataset_version: 1          # v1: data of the committed ant controller (v0: of its 140k-step version, a third as fast)
maze_map: null              # set a list of rows (1 wall, 0 free) to use any other map
env_id: AntMaze_Medium-v5
episode_length: 1000         # dataset episode length (D4RL AntMaze: 1000)
goal_threshold: 0.5         # success radius (D4RL AntMaze)
subgoal_steps: 25           # k (paper App. B: 25 on AntMaze other than ultra)
# V and pi_h see the torso x, y, as in PointMaze: the maze's distances are about positions; null
# gives them the whole 29-d state.
offline_obs_dims: [0, 1]
generator:                  # torchrl_egrpo.data.antmaze (D4RL's procedure)
  action_noise: 0.2
  waypoint_jitter: 0.2
  controller: null          # null: the committed controller (torchrl_egrpo/assets/ant_controller.pt)
  end_on_flip: true         # an ant on its back ends its episode (false: kept to the end, as D4RL)
cpu_pretrain_updates: ${egrpo_for_map:cpu_pretrain_updates,20000,${benchmark.name},${benchmark.maze_map}}
cpu_online_env_steps: 200000
subgoal_mode: ${egrpo_for_map:subgoal_mode,abs,${benchmark.name},${benchmark.maze_map}}   # pi_h's subgoal mode (abs | diff)
cpu_value_gamma: ${egrpo_for_map:cpu_value_gamma,0.99,${benchmark.name},${benchmark.maze_map}}   # V's discount at the cpu preset (paper 0.99)
# On a custom map (maze_map set) the two above are scaled to its size instead of this map's values
# (torchrl_egrpo.envs.mazes.scaled_offline_defaults: ~165 D^2 updates for a diameter of D cells, diff from D = 15).
