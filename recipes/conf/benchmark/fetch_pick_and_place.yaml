# FetchPickAndPlace (gymnasium-robotics FetchPickAndPlace-v4): bring the cube to a goal within 5 cm,
# on the table or (half of the goals) in the air. The long-horizon manipulation task of the paper.
name: fetch_pick_and_place
family: fetch
env_id: FetchPickAndPlace-v4
# dataset id egrpo/fetch/pick-and-place[-hold][-cpu|-tiny]-v0 (-hold: benchmark.generator.hold=true)
dataset_name: pick-and-place${egrpo_if:${benchmark.generator.hold},-hold}
episode_length: 50
goal_threshold: 0.05
# distinct evaluation tasks (reset seeds): each evaluation covers the first online.eval_episodes of them, the
# final one (online.final_eval_episodes: 50) all 50, so its success resolves 0.02 (the default 10 tasks: 0.1)
eval_tasks: 50
# the goals' space (torchrl_egrpo.envs.manipulation.GOAL_SPACES): achieved (the cube, 3-d, the env's own) |
# gripper_object (the gripper and the cube, 6-d, the task goal both at the target, as the official code's
# whole-state goals): pi_h's subgoals, V's goals, the hindsight goals and pi_l's goal; success stays the cube's
goal_space: achieved
subgoal_steps: 15
offline_obs_dims: null       # the whole 25-d state (gripper, object pose and velocities, fingers)
generator:
  # pick_place (phased controller to the goal), pick_elsewhere (to a random target),
  # gripper_only (random waypoints, no grasp), random actions
  behaviour_probs: [0.4, 0.2, 0.25, 0.15]
  gain: 10.0
  action_noise: 0.2
  waypoint_steps: 12
  grasp_fail_prob: 0.3       # pick_place episodes that close above the cube and miss it
  hold: false                # true: hold the cube at the target, closed, instead of opening there (air goals stay)
cpu_pretrain_updates: 20000
cpu_online_env_steps: 30000   # ~10 min per run on one core
