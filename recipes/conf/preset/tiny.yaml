# Seconds: for tests and smoke runs.
name: tiny
dataset_steps: 3000
dataset_suffix: -tiny
pretrain:
  updates: 40
  batch_size: 64
  log_every: 10
  checkpoint_every: 20
  value_hidden: 32
  value_depth: 2
  policy_hidden: 32
  policy_depth: 2
  policy_lr: 3.0e-4         # pi_h's (paper)
  value_polyak: 0.005
  value_lr: 3.0e-4
  value_gamma: 0.99
online:                     # egrpo-train (seconds)
  env_steps: 640
  num_envs: 2
  frames_per_batch: 40
  warmup_frames: 80
  batch_size: 32
  hidden: 32
  depth: 2
  eval_every: 320
  eval_episodes: 2
  final_eval_episodes: 4   # the final policy's evaluation
  num_samples: 4            # pi_h samples averaged per query
  checkpoint_every: 320
  max_episode_steps: 100    # short episodes, so a few hundred steps complete some
offline_rl:                 # the offline phase of the offline-to-online baselines (algorithms with prior actions)
  eval_every: 20      # updates between its evaluations on the tasks (before, every N, after)
  density_updates: 20     # SPOT's VAE updates before the RL ones
