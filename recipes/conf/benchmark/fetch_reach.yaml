# FetchReach (gymnasium-robotics FetchReach-v4): move the gripper to a goal within 5 cm.
name: fetch_reach
family: fetch
env_id: FetchReach-v4
dataset_name: reach          # dataset id egrpo/fetch/reach[-cpu|-tiny]-v0
episode_length: 50           # the env's own episode length (dataset and online)
goal_threshold: 0.05         # the env's distance_threshold (m)
subgoal_steps: 15            # k (paper App. B: 15 on FetchReach, FetchPickAndPlace and SawyerReach)
offline_obs_dims: null       # V and pi_h see the whole 10-d state (gripper position, fingers, velocities)
generator:                   # torchrl_egrpo.data.manipulation: the behaviour mix of the non-expert data
  behaviour_probs: [0.4, 0.4, 0.2]   # goal (P controller to the episode's goal), wander (random waypoints), random
  gain: 10.0
  action_noise: 0.2
  waypoint_steps: 12
  grasp_fail_prob: 0.0       # no object to grasp
cpu_pretrain_updates: 5000
cpu_online_env_steps: 10000
