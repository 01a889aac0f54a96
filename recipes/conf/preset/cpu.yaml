# Minutes on 2 CPU cores.
name: cpu
dataset_steps: 200000
dataset_suffix: -cpu
pretrain:                   # a few minutes on 2 cores
  updates: ${oc.select:benchmark.cpu_pretrain_updates,20000}   # a benchmark may set its own (umaze: 5000, large: 120000)
  batch_size: 256
  log_every: 250
  checkpoint_every: 2000
  value_hidden: 256
  value_depth: 3
  policy_hidden: 256
  policy_depth: 2
  policy_lr: ${oc.select:benchmark.cpu_policy_lr,3.0e-4}   # pi_h's: a benchmark may set its own (cpu_policy_lr); paper 3e-4
  # Few updates on a CPU: a 10x faster target (0.05) lets V propagate across the maze within them,
  # and a larger value learning rate; both measured on pointmaze_medium (BENCHMARKS.md).
  value_polyak: 0.05
  value_lr: 1.0e-3
  value_gamma: ${oc.select:benchmark.cpu_value_gamma,0.99}   # a benchmark may set its own (cpu_value_gamma); paper 0.99
online:                     # egrpo-train: minutes on 2 cores (a benchmark may set its own env-step budget)
  env_steps: ${oc.select:benchmark.cpu_online_env_steps,200000}
  num_envs: 8
  frames_per_batch: 160     # 20 steps of 8 envs, then 160 updates (UTD 1)
  warmup_frames: 2400       # ~ the official 5 episodes of warm-up, on 8 envs
  batch_size: 256
  hidden: 256
  depth: 2
  eval_every: 5000
  eval_episodes: 10
  num_samples: 32
  checkpoint_every: 5000
offline_rl:                 # the offline phase of the offline-to-online baselines (algorithms with prior actions)
  eval_every: 2500    # updates between its evaluations on the tasks (before, every N, after)
  # SPOT's VAE updates before the RL ones: SPOT's and CORL's 1e5. Measured (benchmarks/speed/offline_rl_rates.py, one
  # thread): 20 VAE updates/s, so 83 min, shared by the seeds; a medium run fits 2.5 h, a large one does not
  density_updates: 100000
