# @package _global_
# Cal-QL (Nakamoto et al. 2023), offline to online: CQL (cql.yaml, the same settings) with Q of the policy's
# actions bounded below in CQL's regulariser by a reference value, max(Q(s, a_pi), bound). The reference is the
# Monte-Carlo return in the original; here it is a lower bound of the data's return for the row's goal, exact
# for the reward used (-1 per step, 0 and the end on reaching the goal): -(1 - gamma^(d - 1)) / (1 - gamma) for a
# goal d steps ahead in the row's episode, -1 / (1 - gamma) for one it never reaches. The replay rows relabelled
# to a goal their episode reached D steps on get -(1 - gamma^D) / (1 - gamma) (the buffer's hindsight offsets);
# those that keep the episode's goal get 0 where the step reaches it, -1 / (1 - gamma) elsewhere. The calibration stays on online, as the official Cal-QL (CORL switches it off); offline and online
# rows are mixed 50/50 online (the official mixing ratio).
defaults:
  - cql
  - _self_
algo:
  name: cal_ql
  offline_ratio: 0.5
