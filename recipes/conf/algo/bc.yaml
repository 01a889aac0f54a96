# @package _global_
# Goal-conditioned behaviour cloning: the ceiling of what the dataset's actions alone give (the offline phase's
# own success), for the offline-to-online comparison. The actor maximises log pi(a | s, g) of the dataset's
# actions for goals drawn from V's mixture, i.e. IQL with beta = 0: every advantage weight exp(0 * A) is 1.
# Written as IQL's loss at beta = 0 rather than a loss of its own so that BC and IQL share every other part
# (networks, goals, optimiser, phase and evaluations) and differ in the weights alone; its critics train beside
# it, unused by the actor (about two thirds of its update's cost). Online it goes on as the same loss, BC on the
# dataset and the hindsight-relabelled replay.
defaults:
  - iql
  - _self_
algo:
  name: bc
  settings:
    temperature: 0.0
