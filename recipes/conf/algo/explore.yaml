# @package _global_
# ExPLORe (Li et al. 2023): the prior data *with its actions* (the dataset's controller actions,
# which EGR-PO never sees), labelled with optimistic rewards and mixed 50/50 with online data
# (RLPD-style symmetric sampling, as the paper). Optimism: the task reward of the prior transition
# for a task goal plus coef * RND novelty of (s, a), RND trained on online data only, so prior
# regions the agent has not visited stay attractive. The paper learns the reward from online data;
# our goal-reaching reward is a known function of (achieved goal, goal), so it is used exactly.
# coef 0.2 is our choice: with the error clipped at 5 std the bonus is at most 1, the step cost, so
# an optimistic prior row never pays more than reaching the goal (larger coefs pay the agent to
# wander). SAC settings as sac.yaml (the paper's RLPD uses UTD 20 and 10 critics; we keep EGR-PO's
# UTD 1 and twin critics so every method gets the same update budget).
algo:
  name: explore
  rnd_coef: 0.2
  rnd_input: state_action
  prior_ratio: 0.5
hindsight:
  her_ratio: 0.0
