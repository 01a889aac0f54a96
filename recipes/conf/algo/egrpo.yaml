# @package _global_
# EGR-PO (Huang et al., CoRL 2024): pi_h subgoals for the low-level policy plus the guiding critic Q_g.
# Low-level SAC, hindsight and subgoal settings: the official code's (train.yaml).
algo:
  name: egrpo
  guide_goal: behavior    # Q_g's goal: behavior (the subgoal in force at collection, paper Sec. 4.2) | relabelled (ablation)
  rnd_coef: 0.0           # > 0: an RND novelty bonus on the reward
  rnd_input: next_state   # next_state (Burda et al. 2019) | state_action (ExPLORe)
  prior_ratio: 0.0        # fraction of each batch drawn from the prior transitions (ExPLORe)
