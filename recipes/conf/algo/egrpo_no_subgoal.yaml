# @package _global_
# Ablation: no subgoals. pi_l, its hindsight task and the guidance all use the final goal
# (r_g = tanh(eta (V(s', g) - V(s, g))) with the pretrained V); everything else as egrpo.
algo:
  name: egrpo_no_subgoal
  guide_goal: behavior    # Q_g's goal: behavior (the subgoal in force at collection, paper Sec. 4.2) | relabelled (ablation)
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
