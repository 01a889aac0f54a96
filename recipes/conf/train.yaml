# egrpo-train: the online stage (Algorithm 1, lines 8-16), after the offline stage; and the baselines.
#   egrpo-train benchmark=pointmaze_umaze algo=egrpo preset=cpu seed=0
#   egrpo-train benchmark=pointmaze_medium algo=sac_her preset=cpu seed=0
# The offline stage is egrpo-pretrain's run in run_dir (trained first when missing or short).
# algo: one of conf/algo/*.yaml, each an algorithm registered in torchrl_egrpo.algorithms (algorithm_names());
# it sets algo.name and the algorithm's own settings, and may override hindsight.*, low_level.* (it comes after
# this file). algo.module: the module that registers an algorithm defined outside torchrl_egrpo.
defaults:
  - pretrain
  - _self_
  - algo: egrpo

algo:                        # what the algorithm's registered spec says, recorded with the run (not settings)
  prior: ${egrpo_algo:${algo.name},prior,${oc.select:algo.module,null}}
  goal: ${egrpo_algo:${algo.name},goal,${oc.select:algo.module,null}}
  guidance: ${egrpo_algo:${algo.name},guidance,${oc.select:algo.module,null}}
  learner: ${egrpo_algo:${algo.name},learner,${oc.select:algo.module,null}}

train_dir: runs/train/${run_benchmark}__${algo.name}${tag}__${preset.name}__seed${seed}
tag: ""                      # a variant's label after the algo's name (no '__'), e.g. tag=_k15 with benchmark.subgoal_steps=15
pretrain_seed: null          # the offline stage's seed (null: the run's seed); a sweep may share one
# the offline-to-online baselines (algo.prior=actions): their offline phase on the dataset's actions, shared like the
# offline stage (pretrain_seed); then the same loss goes on online. PEX's phase is IQL's (algo.offline_phase)
offline_rl_dir: runs/pretrain_rl/${run_benchmark}__${oc.select:algo.offline_phase,${algo.name}}__${preset.name}__seed${seed}
offline_rl:
  updates: ${pretrain.updates}   # one budget rule: the updates of EGR-PO's offline stage on this maze (and preset)
  batch_size: ${preset.online.batch_size}
  mixture: [0.2, 0.5, 0.3]    # current / trajectory (geometric at low_level.gamma) / random goals, as V's (paper App. A.2)
  action_eps: 1.0e-4          # the dataset's actions clamped inside (-1, 1): a tanh policy's support
  log_every: 250
  checkpoint_every: 5000
  eval_every: ${preset.offline_rl.eval_every}   # updates between evaluations of the acting policy (0: none)
online:
  env_steps: ${preset.online.env_steps}
  num_envs: ${preset.online.num_envs}
  frames_per_batch: ${preset.online.frames_per_batch}
  warmup_frames: ${preset.online.warmup_frames}   # random actions first, no updates
  update_after: 0             # env steps, the policy acting, before the first update (PEX's code: 5000)
  utd: 1.0                    # updates per env step (official: 20 updates every 20 steps)
  batch_size: ${preset.online.batch_size}
  buffer_size: 1000000
  collector: sync            # sync: collect in this process | multisync: in a worker process, waited for | async: a worker collects the next batch during the updates
  collector_workers: 1        # multisync / async: worker processes, each with num_envs envs
  collector_backend: process  # multisync / async: TorchRL's Collector backend (process | ray | rpc | distributed | submitit)
  write: steps                # steps: sampled from as collected | episodes (null): a step waits for its episode's end
  max_episode_steps: ${oc.select:preset.online.max_episode_steps,null}   # null: the env's own limit (umaze 300, medium 600, large 800)
  eval_max_episode_steps: ${oc.select:preset.online.eval_max_episode_steps,null}  # evaluation episodes' length (null: max_episode_steps'); e.g. shorter training episodes on ultra
  eval_every: ${preset.online.eval_every}         # env steps
  evaluation: inline          # inline: in this process, training waits | worker: a worker process evaluates a copy of the weights while training goes on
  eval_episodes: ${preset.online.eval_episodes}
  final_eval_episodes: ${oc.select:preset.online.final_eval_episodes,50}   # the final policy's evaluation (paper: 50 rollouts)
  # stop before env_steps once the last stop_patience evaluations all reach this success rate (null: never; the
  # final evaluation still decides the printed success). For a demo: a comparison's budget is fixed.
  stop_success: null
  stop_patience: 2
  checkpoint_every: ${preset.online.checkpoint_every}
subgoal:
  interval: 1                 # query pi_h every step (official); k steps is the paper's alternative
  num_samples: ${preset.online.num_samples}       # mean of M pi_h samples (official 32); 1: one sample
  eta: 0.5                    # r_g = tanh(eta * dV); 0.5 = the official 2 sigmoid(dV) - 1
hindsight:
  her_ratio: 0.8
  offsets: exponential        # exponential (official, scale k) | future (HER uniform)
  offset_scale: ${benchmark.subgoal_steps}
  zero_offset_prob: 0.3
low_level:
  hidden: ${preset.online.hidden}
  depth: ${preset.online.depth}
  act: relu
  actor_lr: 3.0e-4
  critic_lr: 8.0e-4
  alpha: 0.04
  fixed_alpha: true
  gamma: 0.99
  polyak: 0.005
  guide_coef_min: 0.3         # c = max(c_min, 1 - update / c_decay) (official)
  guide_decay: 100000
  guide_coef: null            # a constant c instead (the paper's beta)

hydra:
  run:
    dir: ${train_dir}
  sweep:                      # egrpo-train -m ...: Hydra's own per-job records; the runs still go to train_dir
    dir: runs/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
