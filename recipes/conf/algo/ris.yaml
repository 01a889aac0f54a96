# @package _global_
# RIS (Chane-Sane, Schmid and Laptev, ICML 2021): goal-conditioned SAC-style actor-critic whose actor
# is pulled (KL, weight alpha) towards a prior: the target actor aimed at subgoals "imagined" by a
# high-level policy pi_H(s_g | s, g), itself trained online by advantage-weighted regression onto
# buffer states halfway to the goal (torchrl_egrpo.objectives.ris). No prior data; the subgoals only
# shape training, the agent acts on the final goal. Settings: the RIS authors' code (alpha 0.1,
# lambda 0.1, 10 subgoal samples, lr 1e-4 actor / pi_H and 1e-3 critic, Polyak 0.005); the
# relabelling is sac_her's (HER "future", 80% of each batch), the networks EGR-PO's low level.
algo:
  name: ris
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
  ris:
    kl_coef: 0.1            # alpha
    temperature: 0.1        # lambda
    num_subgoals: 10
    subgoal_lr: 1.0e-4
    hidden: ${low_level.hidden}
    depth: ${low_level.depth}
    epsilon: 1.0e-16
hindsight:
  her_ratio: 0.8
  offsets: future
low_level:
  actor_lr: 1.0e-4
  critic_lr: 1.0e-3
