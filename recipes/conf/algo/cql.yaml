# @package _global_
# CQL (Kumar et al. 2020), offline to online: trained first on the dataset's transitions *with their actions*,
# goals from V's mixture and rewards recomputed for them, then fine-tuned online with the same loss at UTD 1,
# hindsight relabelling on the final goal (as sac_her). torchrl_egrpo.objectives.cql.CQLLoss (not torchrl's
# CQLLoss: its module docstring says where that one departs from the reference).
# Settings: CORL's algorithms/finetune/cql.py AntMaze config: alpha 5 offline and online with the Lagrange
# variant (target gap 0.8), 10 sampled actions with importance sampling, the max-target backup, the gap
# clipped at -200, no entropy in the backup, the SAC temperature tuned to entropy -|A|; policy lr 1e-4,
# Q lr 3e-4, tau 0.005. Online batches: the dataset and the replay buffer as CORL's one buffer holding both
# (proportional). The reward as CORL's AntMaze configs rescale it: 10 r - 5 on a 0/1 reward, so 10 r + 5 on our
# -1/0 reward (-5 per step, +5 at the goal); the scale matters to CQL, whose gap holds terms that do not scale.
# Not as CORL: the critics are the preset's low-level networks that every method gets (cpu: 2 x 256), not
# CORL's 5 x 256 critic and 3 x 256 actor. Measured (benchmarks/speed/offline_rl_rates.py, one thread): CORL's
# networks make 1.26 updates/s against 4.05 for ours (30.6 against 8.4 GFLOP per update), so the 20k offline
# updates alone would take 4.4 h, past a run's 2.5 h on this machine.
# Budget and discount: one rule for every method (not CORL's 1M updates at gamma 0.99): the offline phase gets
# the updates of EGR-PO's offline stage on the maze (offline_rl.updates = pretrain.updates) and Q the discount of
# its V (value.gamma: 0.999 on large, where a 0.99 value was measured flat beyond about 10 m; 0.99 elsewhere).
algo:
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
    reward_scale: 10.0        # CORL AntMaze: 10 r - 5 on 0/1, i.e. 10 r + 5 on -1/0
    reward_bias: 5.0
low_level:
  gamma: ${value.gamma}       # one discount rule: V's in EGR-PO's offline stage on this maze (0.999 where it uses it)
  actor_lr: 1.0e-4
  critic_lr: 3.0e-4
  fixed_alpha: false
  alpha: 1.0
online:
  warmup_frames: 0            # the pretrained policy acts from the first step (no random warm-up)
hindsight:
  her_ratio: 0.8
  offsets: future
