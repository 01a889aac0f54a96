# egrpo-ant-controller: SAC on the AntMaze ant in open space, reaching random targets
# (torchrl_egrpo/envs/ant.py); the controller the AntMaze dataset generators follow waypoints with.
#   egrpo-ant-controller seed=0                                   # ~400k env steps, hours on 2 cores
#   egrpo-ant-controller seed=0 export=torchrl_egrpo/assets/ant_controller.pt
# A killed run resumes from run_dir's checkpoint (learner, replay buffer, RNG, metrics).
seed: 0
run_dir: runs/ant_controller/seed${seed}
env_steps: 300000
warmup_frames: 10000          # uniform random actions first, no updates
frames_per_batch: 100
utd: 1.0                      # updates per env step
batch_size: 128                # 2 cores: half the update cost of 256
buffer_size: 1000000
eval_every: 20000             # env steps; evaluation and checkpoint
eval_episodes: 10
eval_max_steps: 400           # 20 s to reach a target 5-10 m away
export: null                  # also copy the final controller here (the committed one: torchrl_egrpo/assets/ant_controller.pt)
export_learner: null          # and its learner.pt (no replay buffer) here, for init_from on another machine
init_from: null               # a learner.pt to continue from when run_dir has no checkpoint
progress: true
logger: csv                   # csv | tensorboard | wandb: the metrics rows, also under run_dir/logs (W&B offline unless WANDB_MODE=online)
threads: 1                    # torch threads (2 cores: leave one to the env / another job)
device: ${oc.env:EGRPO_DEVICE,auto}   # the learner's: auto (cuda when torch sees a GPU, else cpu) | cpu | cuda | cuda:N
env:
  target_distance: [2.0, 8.0] # m, new targets around the ant
  target_radius: 0.5          # reached within (D4RL's AntMaze success radius)
  healthy_reward: 1.0          # Ant-v5's (the committed controller had 0.5 for its first 200k steps)
  terminate_when_flipped: true # end on the ant's back too (Ant-v5 ends on the torso height only)
  reset_noise_scale: 0.1
  max_episode_steps: 500      # 25 s
low_level:                    # torchrl_egrpo.modules.low_level.LowLevelConfig: SAC with a tuned temperature
  hidden: 256
  depth: 2
  act: relu
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  alpha: 0.1
  fixed_alpha: false          # tuned to the target entropy -|A| = -8
  gamma: 0.99
  polyak: 0.005
hydra:
  run:
    dir: ${run_dir}/hydra
  output_subdir: null
