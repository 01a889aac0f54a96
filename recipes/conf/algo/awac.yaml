# @package _global_
# AWAC (Nair et al. 2020), offline to online: trained first on the dataset's transitions *with their actions*,
# goals from V's mixture and rewards recomputed for them, then fine-tuned online with the same loss at UTD 1,
# hindsight relabelling on the final goal (as sac_her).
# Settings: CORL's algorithms/finetune/awac.py (lambda 0.1, weights clipped at 100, learning rate 3e-4, tau
# 0.005); the online batches draw from the dataset and the replay buffer as CORL's single buffer (proportional).
# Budget and discount: one rule for every method (not CORL's 1M updates at gamma 0.99): the offline phase gets
# the updates of EGR-PO's offline stage on the maze (offline_rl.updates = pretrain.updates) and Q the discount of
# its V (value.gamma: 0.999 on large, where a 0.99 value was measured flat beyond about 10 m; 0.99 elsewhere).
algo:
  name: awac
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
  offline_ratio: proportional
  settings:
    lam: 0.1
    max_weight: 100.0
low_level:
  gamma: ${value.gamma}       # one discount rule: V's in EGR-PO's offline stage on this maze (0.999 where it uses it)
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
online:
  warmup_frames: 0            # the pretrained policy acts from the first step (no random warm-up)
hindsight:
  her_ratio: 0.8
  offsets: future
