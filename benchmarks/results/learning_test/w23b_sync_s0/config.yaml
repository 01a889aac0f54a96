benchmark:
  name: pointmaze_umaze
  family: pointmaze
  maze: umaze
  dataset_name: umaze-diverse
  maze_map: null
  env_id: PointMaze_UMaze-v3
  episode_length: 300
  goal_threshold: 0.5
  subgoal_steps: 25
  offline_obs_dims:
  - 0
  - 1
  cpu_pretrain_updates: 5000
  cpu_online_env_steps: 20000
preset:
  name: learn
  dataset_steps: 30000
  dataset_suffix: -learn
  pretrain:
    updates: 1500
    batch_size: 256
    log_every: 100
    checkpoint_every: 1500
    value_hidden: 128
    value_depth: 2
    policy_hidden: 128
    policy_depth: 2
    value_polyak: 0.05
    value_lr: 0.001
  online:
    env_steps: 3000
    num_envs: 4
    frames_per_batch: 80
    warmup_frames: 400
    batch_size: 256
    hidden: 128
    depth: 2
    eval_every: 1000
    eval_episodes: 10
    num_samples: 8
    checkpoint_every: 3000
    max_episode_steps: 150
    eval_max_episode_steps: 300
seed: 0
dataset:
  variant: diverse
  num_steps: 30000
  id: egrpo/pointmaze/umaze-diverse-learn-v0
  overwrite: false
  corruption:
    fraction: null
    remove_region: null
    segments: null
generator:
  p_gain: 10.0
  d_gain: -1.0
  action_noise: 0.5
  waypoint_jitter: 0.2
plot: true
progress: false
run_benchmark: pointmaze_umaze
run_dir: runs/learn23/pretrain
resume: true
logger: csv
pretrain:
  updates: 1500
  batch_size: 256
  log_every: 100
  checkpoint_every: 1500
  diagnose: true
  diag_pairs: 4000
value:
  hidden: 128
  depth: 2
  act: gelu
  goal_rep_dim: null
  obs_dims:
  - 0
  - 1
  gamma: 0.99
  expectile: 0.7
  polyak: 0.05
  lr: 0.001
  mixture:
  - 0.2
  - 0.5
  - 0.3
  deactivate_vmap: true
policy:
  hidden: 128
  depth: 2
  act: mish
  diffusion_steps: 5
  beta_min: 0.1
  beta_max: 10.0
  lr: 0.0003
  alpha: 0.5
  beta: 1.0
  awr: x0
  max_weight: 100.0
  mode: abs
  clip_denoised: 5.0
  obs_dims:
  - 0
  - 1
  mixture:
  - 0.7
  - 0.3
  subgoal_steps: 25
subgoal:
  num_samples: 8
  interval: 1
  eta: 0.5
train_dir: runs/learn24/sync_s0
tag: ''
pretrain_seed: 0
online:
  env_steps: 3000
  num_envs: 4
  frames_per_batch: 80
  warmup_frames: 400
  utd: 1.0
  batch_size: 256
  buffer_size: 1000000
  collector: sync
  collector_workers: 1
  collector_backend: process
  write: steps
  max_episode_steps: 150
  eval_max_episode_steps: 300
  eval_every: 1000
  evaluation: inline
  eval_episodes: 10
  checkpoint_every: 3000
hindsight:
  her_ratio: 0.8
  offsets: exponential
  offset_scale: 25
  zero_offset_prob: 0.3
low_level:
  hidden: 128
  depth: 2
  act: relu
  actor_lr: 0.0003
  critic_lr: 0.0008
  alpha: 0.04
  fixed_alpha: true
  gamma: 0.99
  polyak: 0.005
  guide_coef_min: 0.3
  guide_decay: 100000
  guide_coef: null
algo:
  name: egrpo
  prior: observations
  goal: subgoal
  guidance: true
  guide_goal: behavior
  learner: sac
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
