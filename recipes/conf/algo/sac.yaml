# @package _global_
# SAC on the final goal, sparse reward (-1 per step, 0 and termination at the goal), no prior data:
# the paper's "Online" baseline. The SAC settings are EGR-PO's low level (train.yaml: official
# EGR-PO code, alpha 0.04 fixed, lr 3e-4 / 8e-4, UTD 1), so the comparison isolates the method.
algo:
  name: sac
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
hindsight:
  her_ratio: 0.0          # no relabelling: every sample keeps its task goal
