# The paper's sizes (D4RL maze2d: 1M steps).
name: paper
dataset_steps: 1000000
dataset_suffix: ""
pretrain:                   # paper / official sizes (GPU-scale)
  updates: 1000000
  batch_size: 1024
  log_every: 1000
  checkpoint_every: 10000
  value_hidden: 512
  value_depth: 3
  policy_hidden: 512
  policy_depth: 3
  policy_lr: 3.0e-4         # pi_h's (paper)
  value_polyak: 0.005
  value_lr: 3.0e-4
  value_gamma: 0.99
online:                     # official code sizes
  env_steps: 1000000
  num_envs: 8
  frames_per_batch: 160
  warmup_frames: 4000
  batch_size: 1024
  hidden: 512
  depth: 3
  eval_every: 10000
  eval_episodes: 20
  num_samples: 32
  checkpoint_every: 10000
offline_rl:                 # the offline phase of the offline-to-online baselines (algorithms with prior actions)
  eval_every: 50000   # updates between its evaluations on the tasks (before, every N, after)
  density_updates: 100000 # SPOT's VAE updates before the RL ones (SPOT: 1e5)
