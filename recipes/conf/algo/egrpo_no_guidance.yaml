# @package _global_
# Ablation: no guiding critic (Q_g's weight 0: plain SAC on pi_h's subgoals); everything else as egrpo.
algo:
  name: egrpo_no_guidance
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
