# About a minute on 2 cores: the smallest budget at which EGR-PO still learns PointMaze UMaze.
# The default test suite's learning test runs it (tests/test_learning.py; how it was sized is there).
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
  policy_lr: 3.0e-4         # pi_h's (paper)
  value_polyak: 0.05        # the cpu preset's: V must cross the maze within few updates
  value_lr: 1.0e-3
  value_gamma: 0.99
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
  max_episode_steps: 150    # training episodes (more of them); evaluation keeps the env's 300 steps
  eval_max_episode_steps: 300
offline_rl:                 # the offline phase of the offline-to-online baselines (algorithms with prior actions)
  eval_every: 500     # updates between its evaluations on the tasks (before, every N, after)
  density_updates: 20     # SPOT's VAE updates before the RL ones
