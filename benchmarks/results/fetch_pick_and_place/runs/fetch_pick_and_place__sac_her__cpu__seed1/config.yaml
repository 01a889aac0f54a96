benchmark:
  name: fetch_pick_and_place
  family: fetch
  env_id: FetchPickAndPlace-v4
  dataset_name: pick-and-place-hold
  episode_length: 50
  goal_threshold: 0.05
  eval_tasks: 50
  goal_space: achieved
  subgoal_steps: 15
  offline_obs_dims: null
  generator:
    behaviour_probs:
    - 0.4
    - 0.2
    - 0.25
    - 0.15
    gain: 10.0
    action_noise: 0.2
    waypoint_steps: 12
    grasp_fail_prob: 0.3
    hold: true
  cpu_pretrain_updates: 20000
  cpu_online_env_steps: 30000
preset:
  name: cpu
  dataset_steps: 200000
  dataset_suffix: -cpu
  pretrain:
    updates: 20000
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
    value_gamma: 0.99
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
seed: 1
dataset:
  variant: diverse
  num_steps: 200000
  id: egrpo/fetch/pick-and-place-hold-cpu-v0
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
run_benchmark: fetch_pick_and_place
run_dir: /work/main/runs/studies/fetch_h/pretrain/fetch_pick_and_place__achieved
resume: true
logger: csv
device: auto
pretrain:
  updates: 20000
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
  obs_dims: null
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
  advantage: value
  mode: abs
  clip_denoised: 5.0
  obs_dims: null
  mixture:
  - 0.7
  - 0.3
  subgoal_steps: 15
subgoal:
  num_samples: 32
  support: data
  select: mean
  interval: 1
  eta: 0.5
algo:
  prior: none
  goal: final
  guidance: false
  learner: sac
  name: sac_her
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
train_dir: /work/main/runs/studies/fetch_h/train/fetch_pick_and_place__sac_her__cpu__seed1
tag: ''
pretrain_seed: 0
offline_rl_dir: runs/pretrain_rl/fetch_pick_and_place__sac_her__cpu__seed1
offline_rl:
  updates: 20000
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
  env_steps: 200000
  num_envs: 8
  frames_per_batch: 160
  warmup_frames: 2400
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
  eval_every: 10000
  evaluation: inline
  eval_episodes: 10
  final_eval_episodes: 50
  stop_success: null
  stop_patience: 2
  checkpoint_every: 5000
hindsight:
  her_ratio: 0.8
  offsets: future
  offset_scale: 15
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
provenance:
  commit: 8b2b5126667a2adf2b35253de12747e6894aeff4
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
