benchmark:
  name: antmaze_umaze
  family: antmaze
  maze: umaze
  dataset_name: umaze-diverse
  dataset_version: 1
  maze_map: null
  env_id: AntMaze_UMaze-v5
  episode_length: 1000
  goal_threshold: 0.5
  subgoal_steps: 25
  offline_obs_dims:
  - 0
  - 1
  generator:
    action_noise: 0.2
    waypoint_jitter: 0.2
    controller: null
    end_on_flip: true
  cpu_pretrain_updates: 5000
  cpu_online_env_steps: 100000
preset:
  name: cpu
  dataset_steps: 200000
  dataset_suffix: -cpu
  pretrain:
    updates: 5000
    batch_size: 256
    log_every: 250
    checkpoint_every: 2000
    value_hidden: 256
    value_depth: 3
    policy_hidden: 256
    policy_depth: 2
    value_polyak: 0.05
    value_lr: 0.001
  online:
    env_steps: 100000
    num_envs: 8
    frames_per_batch: 160
    warmup_frames: 2400
    batch_size: 256
    hidden: 256
    depth: 2
    eval_every: 5000
    eval_episodes: 10
    num_samples: 32
    checkpoint_every: 5000
seed: 0
dataset:
  variant: diverse
  num_steps: 200000
  id: egrpo/antmaze/umaze-diverse-cpu-v1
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
run_dir: runs/pretrain/antmaze_umaze__diverse__cpu__seed0
resume: true
logger: csv
pretrain:
  updates: 5000
  batch_size: 256
  log_every: 250
  checkpoint_every: 2000
  diagnose: true
  diag_pairs: 4000
value:
  hidden: 256
  depth: 3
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
  hidden: 256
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
  num_samples: 32
  clip_denoised: 5.0
  obs_dims:
  - 0
  - 1
  mixture:
  - 0.7
  - 0.3
  subgoal_steps: 25
train_dir: runs/train_long/antmaze_umaze__egrpo__cpu__seed0
tag: ''
pretrain_seed: 0
online:
  env_steps: 40000
  num_envs: 8
  frames_per_batch: 160
  warmup_frames: 2400
  utd: 1.0
  batch_size: 256
  buffer_size: 1000000
  max_episode_steps: null
  eval_max_episode_steps: null
  eval_every: 2500
  eval_episodes: 10
  checkpoint_every: 5000
subgoal:
  interval: 1
  num_samples: 32
  eta: 0.5
hindsight:
  her_ratio: 0.8
  offsets: exponential
  offset_scale: 25
  zero_offset_prob: 0.3
low_level:
  hidden: 256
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
  learner: sac
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
