# SawyerReach: the paper's multiworld SawyerReach on its maintained successor, metaworld's Sawyer
# reach-v3 (torchrl_egrpo.envs.manipulation.SawyerReachGoalEnv): move the end effector to a random goal
# within 5 cm. Observation = achieved goal = the 3-d end-effector position, 3-d position action.
name: sawyer_reach
family: sawyer
env_id: reach-v3
dataset_name: reach          # dataset id egrpo/sawyer/reach[-cpu|-tiny]-v0
episode_length: 50           # as multiworld's SawyerReach and Fetch (the scripted reach needs 23-32 steps)
goal_threshold: 0.05         # reach-v3's success radius (m)
subgoal_steps: 15            # k (paper App. B: 15 on SawyerReach)
offline_obs_dims: null       # the whole 3-d state
generator:                   # torchrl_egrpo.data.manipulation: the behaviour mix of the non-expert data
  behaviour_probs: [0.4, 0.4, 0.2]   # goal (P controller to the episode's goal), wander (random waypoints), random
  gain: 25.0                 # an action unit moves the Sawyer 1 cm: 25 closes a quarter of the gap per step
  action_noise: 0.3
  waypoint_steps: 12
  grasp_fail_prob: 0.0       # no object to grasp
cpu_pretrain_updates: 5000
cpu_online_env_steps: 10000
