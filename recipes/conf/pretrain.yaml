# egrpo-pretrain: the offline stage (V and pi_h together, Algorithm 1 lines 1-7).
#   egrpo-pretrain benchmark=pointmaze_medium preset=cpu seed=0
# The dataset config (benchmark, preset, dataset.*) is egrpo-data's; a missing dataset is generated first.
defaults:
  - data
  - _self_

# the benchmark's part of run names: the benchmark, or benchmark-maze on another map
run_benchmark: ${egrpo_run_benchmark:${benchmark.name},${oc.select:benchmark.maze,null},${oc.select:benchmark.maze_map,null}}
run_dir: runs/pretrain/${run_benchmark}__${dataset.variant}__${preset.name}__seed${seed}
resume: true                  # continue from run_dir/checkpoint.pt when it exists
logger: csv                   # csv | tensorboard | wandb (pip extras [tensorboard], [wandb]; W&B runs offline unless WANDB_MODE=online)
# where the networks train: auto (cuda when torch sees a GPU, else cpu) | cpu | cuda | cuda:N. Not part of the run's
# identity: a run may resume on another device. EGRPO_DEVICE sets the default (the test suite sets cpu).
device: ${oc.env:EGRPO_DEVICE,auto}
pretrain:
  updates: ${preset.pretrain.updates}
  batch_size: ${preset.pretrain.batch_size}
  log_every: ${preset.pretrain.log_every}
  checkpoint_every: ${preset.pretrain.checkpoint_every}
  diagnose: true              # value Spearman and subgoal quality at the end (mazes)
  diag_pairs: 4000
value:                        # V(s, g): paper Sec. 4.1, Eq. 3 (goals App. A.2, sizes Table 1)
  hidden: ${preset.pretrain.value_hidden}
  depth: ${preset.pretrain.value_depth}
  act: gelu
  goal_rep_dim: null          # e.g. 10: length-normalised goal representation (paper appendix)
  obs_dims: ${benchmark.offline_obs_dims}   # observation entries V sees (null: the whole state)
  gamma: ${preset.pretrain.value_gamma}   # paper 0.99 (the cpu preset: a benchmark may set its own, cpu_value_gamma)
  expectile: 0.7
  polyak: ${preset.pretrain.value_polyak}   # paper 0.005
  lr: ${preset.pretrain.value_lr}           # paper 3e-4
  mixture: [0.2, 0.5, 0.3]    # current / trajectory (geometric) / random goals
  deactivate_vmap: true       # loop over the twin heads: faster than vmap on 2 CPU cores (BENCHMARKS.md); false on GPU
policy:                       # pi_h: paper Sec. 4.1, Eqs. 4-7 (schedule App. A.1, Eq. 12; goals App. A.2 and B)
  hidden: ${preset.pretrain.policy_hidden}
  depth: ${preset.pretrain.policy_depth}
  act: mish
  diffusion_steps: 5          # N
  beta_min: 0.1
  beta_max: 10.0
  lr: ${preset.pretrain.policy_lr}   # paper 3e-4 (the cpu preset: a benchmark may set its own, cpu_policy_lr)
  alpha: 0.5                  # paper; the official code uses 1.0
  beta: 1.0
  awr: x0                     # x0 (official: AWR on full-chain samples) | eps (ELBO surrogate)
  max_weight: 100.0
  advantage: value             # AWR's advantage: value (paper Eq. 14: V(s_sub, g) - V(s, g)) | steps (the steps nearer
                              # the goal that V implies; a discounted V's advantage flattens far from the goal)
  mode: ${oc.select:benchmark.subgoal_mode,abs}   # abs | diff (official maze2d: subgoal as offset from achieved_goal); a benchmark may set its own
  clip_denoised: 5.0          # clamp predicted x0 (normalised units); null disables
  obs_dims: ${benchmark.offline_obs_dims}   # observation entries pi_h sees (null: the whole state)
  mixture: [0.7, 0.3]         # trajectory / random goals (paper; official maze2d [0.5, 0.5])
  subgoal_steps: ${benchmark.subgoal_steps}
subgoal:
  num_samples: 32             # M, pi_h samples averaged per subgoal query (official 32; 1: one sample); the diagnostics'
                              # and the online stage's (egrpo-train sets its own); not part of the offline stage's identity
  support: data               # data: every subgoal clamped to the box of the dataset's achieved goals (never off the map
                              # or far outside the data); points: then onto the nearest of them, or the query's goal
                              # where nearer (never inside a PointMaze wall); reachable: onto the nearest of the states the data
                              # reaches in k steps from the 32 data states nearest s (mostly the side of a wall s is on);
                              # null: as the chain gives it (what runs whose config lacks this key did).
                              # A query setting like M: not part of the offline stage's identity, part of an online run's
  select: mean                # how M samples become one subgoal: mean (official) | path (the sample with the fewest
                              # steps d(s, g_j) + d(g_j, g) that V implies: reachable from s, and on the way); a query setting too

hydra:
  run:
    dir: ${run_dir}
