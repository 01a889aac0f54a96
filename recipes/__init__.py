"""The Hydra apps of torchrl_egrpo (egrpo-data, egrpo-pretrain, egrpo-train, egrpo-diagnose, egrpo-ant-controller,
egrpo-analyze) and their configs."""

from omegaconf import OmegaConf

from torchrl_egrpo.algorithms import algorithm
from torchrl_egrpo.envs.goal_env import map_setting, run_benchmark_name


def algorithm_record(name: str, key: str, module: str | None = None):
    """What a run's config records of its algorithm's registered spec (``algo.prior``, ``goal``, ``guidance``,
    ``learner``; conf/train.yaml)."""
    return algorithm(name, module).record[key]


# run directories name the maze when it is not the benchmark's own (conf/pretrain.yaml, conf/train.yaml)
OmegaConf.register_new_resolver("egrpo_run_benchmark", run_benchmark_name, replace=True)
# a custom map's offline settings scale with its size (conf/benchmark/pointmaze_*.yaml, antmaze_*.yaml)
OmegaConf.register_new_resolver("egrpo_for_map", map_setting, replace=True)
# a dataset name's suffix for a generator option that is on, e.g. pick-and-place-hold (conf/benchmark/fetch_*.yaml)
OmegaConf.register_new_resolver("egrpo_if", lambda flag, text: text if bool(flag) else "", replace=True)
# an algorithm's spec, recorded in the run's config (conf/train.yaml)
OmegaConf.register_new_resolver("egrpo_algo", algorithm_record, replace=True)
