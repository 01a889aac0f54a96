# @package _global_
# SAC + random network distillation (Burda et al. 2019): reward + coef * RND error of the next
# state (divided by its running std, clipped at 5), predictor (torchrl RNDLoss) trained on 25% of
# each batch at lr 1e-4 (the paper's). coef 0.1 keeps the bonus below the -1 step cost, so reaching
# the goal still pays (our choice; with coef >= 1 the agent is paid to wander). SAC settings as sac.yaml.
algo:
  name: sac_rnd
  rnd_coef: 0.1
  rnd_input: next_state
  prior_ratio: 0.0
hindsight:
  her_ratio: 0.0
