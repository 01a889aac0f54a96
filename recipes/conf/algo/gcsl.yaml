# @package _global_
# Goal-conditioned supervised learning (Ghosh et al. 2021): every sample relabelled to a state
# reached later in its episode (uniform future offsets, her_ratio 1), actor fitted by maximum
# likelihood of the agent's own action; no critic. Exploration: the stochastic policy.
algo:
  name: gcsl
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
hindsight:
  her_ratio: 1.0
  offsets: future
