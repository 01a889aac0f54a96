benchmark:
  name: pointmaze_large
  family: pointmaze
  maze: large
  dataset_name: large-diverse
  maze_map: null
  env_id: PointMaze_Large-v3
  episode_length: 800
  goal_threshold: 0.5
  subgoal_steps: 25
  offline_obs_dims:
  - 0
  - 1
  cpu_online_env_steps: 30000
  subgoal_mode: diff
  cpu_value_gamma: 0.999
  cpu_pretrain_updates: 120000
preset:
  name: cpu
  dataset_steps: 200000
  dataset_suffix: -cpu
  pretrain:
    updates: 120000
    batch_size: 256
    log_every: 250
    checkpoint_every: 2000
    value_hidden: 256
    value_depth: 3
    policy_hidden: 256
    policy_depth: 2
    policy_lr: 0.0003
    value_polyak: 0.05
    value_lr: 0.001
    value_gamma: 0.999
  online:
    env_steps: 30000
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
  offline_rl:
    eval_every: 2500
    density_updates: 100000
seed: 0
dataset:
  variant: diverse
  num_steps: 200000
  id: egrpo/pointmaze/large-diverse-cpu-v0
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
run_benchmark: pointmaze_large
run_dir: runs/studies/o2o/stage/pointmaze_large
resume: true
logger: csv
device: auto
pretrain:
  updates: 120000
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
  gamma: 0.999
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
  advantage: value
  mode: diff
  clip_denoised: 5.0
  obs_dims:
  - 0
  - 1
  mixture:
  - 0.7
  - 0.3
  subgoal_steps: 25
subgoal:
  num_samples: 32
  support: data
  select: mean
  interval: 1
  eta: 0.5
algo:
  prior: actions
  goal: final
  guidance: false
  learner: cql
  name: cql
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
  offline_ratio: proportional
  settings:
    cql_alpha: 5.0
    lagrange: true
    target_gap: 0.8
    num_actions: 10
    temperature: 1.0
    clip_min: -200.0
    max_target_backup: true
    backup_entropy: false
    reward_scale: 10.0
    reward_bias: 5.0
train_dir: runs/studies/o2o/train/pointmaze_large__cql_u60k__s0
tag: _u60k
pretrain_seed: 0
offline_rl_dir: runs/studies/o2o/phase/pointmaze_large__cql_u60k
offline_rl:
  updates: 60000
  batch_size: 256
  mixture:
  - 0.2
  - 0.5
  - 0.3
  action_eps: 0.0001
  log_every: 250
  checkpoint_every: 5000
  eval_every: 2500
online:
  env_steps: 30000
  num_envs: 8
  frames_per_batch: 160
  warmup_frames: 0
  update_after: 0
  utd: 1.0
  batch_size: 256
  buffer_size: 1000000
  collector: sync
  collector_workers: 1
  collector_backend: process
  write: steps
  max_episode_steps: null
  eval_max_episode_steps: null
  eval_every: 5000
  evaluation: inline
  eval_episodes: 10
  final_eval_episodes: 50
  checkpoint_every: 5000
hindsight:
  her_ratio: 0.8
  offsets: future
  offset_scale: 25
  zero_offset_prob: 0.3
low_level:
  hidden: 256
  depth: 2
  act: relu
  actor_lr: 0.0001
  critic_lr: 0.0003
  alpha: 1.0
  fixed_alpha: false
  gamma: 0.999
  polyak: 0.005
  guide_coef_min: 0.3
  guide_decay: 100000
  guide_coef: null
provenance:
  commit: 0a0dcef4622fd7517917b179887f54cac1ef9c69
  dirty: false
  python: 3.11.7
  packages:
    torchrl_egrpo: 0.1.0
    torch: 2.13.0+cpu
    torchrl: 0.14.1
    tensordict: 0.14.3
    gymnasium: 1.4.0
    gymnasium_robotics: 1.4.2
    mujoco: 3.3.0
    metaworld: 3.1.1
    minari: 0.5.4
    hydra-core: 1.3.8
    numpy: 2.4.6
    scipy: 1.17.1
