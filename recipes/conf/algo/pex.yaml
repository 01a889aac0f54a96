# @package _global_
# PEX (Zhang et al. 2023), offline to online: IQL offline (iql.yaml, the same settings); online, the trained policy
# is frozen as pi_off and a new pi_on joins it. Each step takes pi_off's or pi_on's action with probabilities
# softmax(alpha [Q(s, a_off), Q(s, a_on)]), alpha = 10 (an evaluation: the modes and the better-valued one);
# critics and V go on with IQL's losses, IQL's weighted regression trains pi_on alone. Online batches half
# offline, half online. Settings: PEX's own code (inverse temperature 10) on IQL's AntMaze settings.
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
