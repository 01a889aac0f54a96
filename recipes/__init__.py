"""The Hydra apps of torchrl_egrpo (egrpo-data, egrpo-pretrain, egrpo-train, egrpo-ant-controller) and their configs."""

from omegaconf import OmegaConf

from torchrl_egrpo.envs.goal_env import run_benchmark_name

# run directories name the maze when it is not the benchmark's own (conf/pretrain.yaml, conf/train.yaml)
OmegaConf.register_new_resolver("egrpo_run_benchmark", run_benchmark_name, replace=True)
