seed: 0
run_dir: runs/ant_controller/seed0
env_steps: 260000
warmup_frames: 10000
frames_per_batch: 100
utd: 1.0
batch_size: 128
buffer_size: 1000000
eval_every: 20000
eval_episodes: 10
eval_max_steps: 400
export: torchrl_egrpo/assets/ant_controller.pt
export_learner: torchrl_egrpo/assets/ant_controller_learner.pt
init_from: null
progress: false
threads: 1
env:
  target_distance:
  - 2.0
  - 8.0
  target_radius: 0.5
  healthy_reward: 1.0
  terminate_when_flipped: true
  reset_noise_scale: 0.1
  max_episode_steps: 500
low_level:
  hidden: 256
  depth: 2
  act: relu
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha: 0.1
  fixed_alpha: false
  gamma: 0.99
  polyak: 0.005
