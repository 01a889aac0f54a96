# @package _global_
# PEX (Zhang et al. 2023), offline to online: IQL offline (iql.yaml, the same settings); online, the trained policy
# is frozen as pi_off and a new pi_on joins it. Each step takes pi_off's mode or pi_on's sample with probabilities
# softmax(alpha [Q(s, a_off), Q(s, a_on)]), alpha = 10; an evaluation is epsilon-greedy at 0.1 in pi_on's action
# and in the choice (PEX's code). Critics and V go on with IQL's losses on the batch's actions; IQL's weighted
# regression trains pi_on alone, onto the policy set's own actions. Online batches half offline, half online;
# the first update after 5000 online env steps, the policy set acting. Settings: PEX's own code (inverse
# temperature 10, its main_online.py's initial_collection_steps) on IQL's AntMaze settings.
# The offline phase is IQL's own (offline_phase: iql): PEX and IQL runs share one phase directory.
defaults:
  - iql
  - _self_
algo:
  name: pex
  offline_phase: iql
  offline_ratio: 0.5
  settings:
    inv_temperature: 10.0
    eval_epsilon: 0.1
online:
  update_after: 5000          # PEX's code: 5000 env steps of the policy set before the first update
