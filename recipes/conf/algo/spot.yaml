# @package _global_
# SPOT (Wu et al. 2022), offline to online: TD3 with a density model of the data's actions, a conditional VAE of
# a given (s, g), trained first on the dataset's transitions *with their actions* and then frozen; the actor's
# loss is -Q / mean|Q| + lambda * (-ELBO of its action). Fine-tuned online with the same loss at UTD 1 and lambda
# cooled as lambda * max(0.2, 1 - t / T) over the online updates; hindsight relabelling on the final goal.
# Settings: SPOT's code and CORL's algorithms/finetune/spot.py: VAE hidden 750, latent 2 |A|, KL weight 0.5,
# lr 1e-3; lambda 0.25 / 0.05 / 0.025 on small / medium / large mazes (spot_lambda_by_maze); TD3's target
# noise 0.2 clipped at 0.5, the actor every 2 updates, exploration noise 0.1; lr 1e-4 actor, 3e-4 critic.
# The VAE's updates (density_updates) come before offline_rl.updates of TD3. At the switch to online, as CORL's
# fine-tuning: fresh optimiser states for the actor and the critics, and the discount raised to 0.995 (online_gamma;
# CORL: 0.99 offline, 0.995 online), never lowered (PointMaze large keeps its 0.999). Online batches: the
# dataset and the replay buffer as CORL's one buffer holding both (proportional).
# Budget and discount: one rule for every method (not CORL's 1M updates at gamma 0.99): the offline phase gets
# the updates of EGR-PO's offline stage on the maze (offline_rl.updates = pretrain.updates) and Q the discount of
# its V (value.gamma: 0.999 on large, where a 0.99 value was measured flat beyond about 10 m; 0.99 elsewhere).
algo:
  name: spot
  rnd_coef: 0.0
  rnd_input: next_state
  prior_ratio: 0.0
  offline_ratio: proportional
  settings:
    lam: ${oc.select:spot_lambda_by_maze.${oc.select:benchmark.maze,none},0.05}   # 0.05 without a maze
    density_updates: ${oc.select:preset.offline_rl.density_updates,10000}
    vae_hidden: 750
    vae_beta: 0.5
    vae_lr: 1.0e-3
    policy_delay: 2
    policy_noise: 0.2
    noise_clip: 0.5
    exploration_noise: 0.1
    lambda_floor: 0.2
    online_gamma: 0.995
low_level:
  gamma: ${value.gamma}       # one discount rule: V's in EGR-PO's offline stage on this maze (0.999 where it uses it)
  actor_lr: 1.0e-4
  critic_lr: 3.0e-4
online:
  warmup_frames: 0            # the pretrained policy acts from the first step (no random warm-up)
hindsight:
  her_ratio: 0.8
  offsets: future
# SPOT's density weight by the maze's size (CORL's configs/finetune/spot/antmaze: 0.25 on umaze, 0.05 on
# medium-play, 0.025 on medium-diverse and large); medium keeps medium-play's 0.05, the stronger constraint (not
# measured against 0.025); giant and ultra are larger than large. Online lambda cools to lambda_floor x lambda over
# the online updates (CORL's AntMaze configs: lambd_cool, lambd_end 0.2); measured on PointMaze medium
# (BENCHMARKS.md), the cooling is what takes SPOT from 1.0 at 5k env steps to 0.2-0.4 at 20k.
spot_lambda_by_maze:
  umaze: 0.25
  medium: 0.05
  large: 0.025
  giant: 0.025
  ultra: 0.025
