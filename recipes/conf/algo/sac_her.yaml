# @package _global_
# SAC + hindsight experience replay (Andrychowicz et al. 2017): the "future" strategy with
# k = 4 relabelled goals per real one, i.e. 80% of each batch relabelled to a later achieved goal
# of the same episode, uniformly. SAC settings as sac.yaml.
algo:
  name: sac_her
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
hindsight:
  her_ratio: 0.8
  offsets: future
