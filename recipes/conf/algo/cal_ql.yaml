# @package _global_
# Cal-QL (Nakamoto et al. 2023), offline to online: CQL (cql.yaml, the same settings) with Q of the policy's
# actions bounded below in CQL's regulariser by a reference value, max(Q(s, a_pi), bound). The reference is the
# Monte-Carlo return in the original; here it is a lower bound of the data's return for the row's goal, exact
# for the reward used (-1 per step, 0 and the end on reaching the goal): -(1 - gamma^(d - 1)) / (1 - gamma) for a
# goal d steps ahead in the row's episode, -1 / (1 - gamma) for one it never reaches. The replay rows relabelled
# to a goal their episode reached D steps on get -(1 - gamma^D) / (1 - gamma) (the buffer's hindsight offsets);
# those that keep the episode's goal get their episode's return-to-go, as the official Cal-QL computes it for each
# online episode: the path's return where the episode ends on the goal, -1 / (1 - gamma) where it never reaches it
# (the official sparse-reward case). The bounds are returns of the reward CQL rescales (cql.yaml: 10 r + 5), as
# the official code computes them on its rescaled reward. The calibration stays on online, as the official
# Cal-QL (CORL switches it off); offline and online rows are mixed 50/50 online (the official mixing ratio).
# Not as the official Cal-QL: the critics are the preset's (cpu: 2 x 256), not its 4 x 256 (measured,
# benchmarks/speed/offline_rl_rates.py, one thread: 1.70 updates/s against 3.71, so 20k offline updates would take 3.3 h).
defaults:
  - cql
  - _self_
algo:
  name: cal_ql
  offline_ratio: 0.5
