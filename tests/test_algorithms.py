"""The algorithm registry: one spec per algorithm, the one place that says how it is built.

An algorithm of a user's own is its module, its yaml and its test: the first test below writes exactly those
(a module that registers a spec through the public API and a yaml in a config directory of its own) and trains
it at the tiny preset through egrpo-train's command line, touching no file of the package.
"""

from __future__ import annotations

import csv
import json
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from conftest import run_app
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from torchrl_egrpo.algorithms import Algorithm, algorithm, algorithm_names, register, unregister

ROOT = Path(__file__).resolve().parents[1]
ALGO_CONF = ROOT / "recipes" / "conf" / "algo"

TOY_MODULE = '''
"""A toy algorithm: SAC on the final goal whose learner reports one metric of its own."""
from torchrl_egrpo.algorithms import Algorithm, register
from torchrl_egrpo.learners import OnlineLearner, make_online_learner


class ToyLearner(OnlineLearner):
    def update(self, batch):
        return {**super().update(batch), "toy_marker": 1.0}


def build(inputs):
    sac = make_online_learner(inputs.actor, inputs.qvalue, None, inputs.low_level)
    return ToyLearner(sac.loss, polyak=inputs.low_level.polyak, actor_lr=inputs.low_level.actor_lr,
                      critic_lr=float(inputs.algo.critic_lr))


register(Algorithm(name="toy_sac", summary="a toy", prior="none", learner="toy", build=build))
'''

TOY_YAML = """
# @package _global_
algo:
  name: toy_sac
  module: toy_algo_module
  critic_lr: 1.0e-3
hindsight:
  her_ratio: 0.8
  offsets: future
"""


@pytest.fixture
def toy_algorithm(tmp_path, monkeypatch):
    """The toy's module on the import path and its yaml under ``conf/algo`` of a directory of its own."""
    (tmp_path / "toy_algo_module.py").write_text(textwrap.dedent(TOY_MODULE))
    (tmp_path / "conf" / "algo").mkdir(parents=True)
    (tmp_path / "conf" / "algo" / "toy_sac.yaml").write_text(TOY_YAML)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    unregister("toy_sac")
    sys.modules.pop("toy_algo_module", None)


def test_an_algorithm_of_ones_own_is_its_module_and_its_yaml_and_it_trains(tmp_path, minari_root, toy_algorithm):
    assert "toy_sac" not in algorithm_names()  # registered when egrpo-train imports algo.module
    out = run_app(
        "egrpo_recipes.train", "benchmark=pointmaze_umaze", "preset=tiny", "algo=toy_sac", "progress=false",
        f"hydra.searchpath=[file://{toy_algorithm / 'conf'}]", f"train_dir={tmp_path / 'train'}",
        f"run_dir={tmp_path / 'pretrain'}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    train = tmp_path / "train"
    with open(train / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 320, 640]
    assert float(rows[-1]["train/toy_marker"]) == 1.0  # the toy's own learner did the updates
    summary = json.loads((train / "summary.json").read_text())
    assert summary["algo"] == "toy_sac" and summary["updates"] == 640 - 80
    config = yaml.safe_load((train / "config.yaml").read_text())
    assert config["algo"]["prior"] == "none" and config["algo"]["learner"] == "toy"  # its spec, recorded
    assert not (tmp_path / "pretrain").exists()  # prior none: no offline stage
    assert algorithm("toy_sac").learner == "toy"


def test_every_algo_yaml_is_a_registered_algorithm_and_every_algorithm_has_its_yaml():
    yamls = {p.stem: yaml.safe_load(p.read_text())["algo"]["name"] for p in ALGO_CONF.glob("*.yaml")}
    assert all(stem == name for stem, name in yamls.items()), yamls
    assert set(yamls) == set(algorithm_names())


@pytest.mark.parametrize("name", algorithm_names())
def test_each_algo_config_records_its_spec(name):
    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        cfg = compose("train", overrides=[f"algo={name}", "preset=tiny"])
    spec = algorithm(name)
    assert {k: cfg.algo[k] for k in spec.record} == spec.record
    from egrpo_recipes.checks import check_algo

    check_algo(cfg.algo, cfg.online)  # every shipped algorithm passes its own checks


def test_a_spec_is_checked_when_it_is_made_and_registered():
    def build(inputs):
        raise AssertionError("not built here")

    with pytest.raises(ValueError, match="need the offline stage"):
        Algorithm(name="bad", summary="", prior="none", learner="sac", build=build, goal="subgoal")
    with pytest.raises(ValueError, match="prior must be one of"):
        Algorithm(name="bad", summary="", prior="actionz", learner="sac", build=build)
    with pytest.raises(ValueError, match="already registered"):
        register(Algorithm(name="sac", summary="", prior="none", learner="sac", build=build))
    with pytest.raises(ValueError, match="unknown algo 'nope'.*algo.module"):
        algorithm("nope")


def test_an_algorithms_own_record_is_not_a_setting():
    from egrpo_recipes.checks import check_algo

    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        cfg = compose("train", overrides=["algo=sac", "preset=tiny", "algo.prior=observations"])
    with pytest.raises(ValueError, match="algo.prior is fixed by the registered algorithm 'sac'"):
        check_algo(cfg.algo, cfg.online)
    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        cfg = compose("train", overrides=["algo=sac", "preset=tiny", "algo.rnd_coef=-1"])
    with pytest.raises(ValueError, match="algo.rnd_coef must be >= 0"):
        check_algo(cfg.algo, cfg.online)
    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        cfg = compose("train", overrides=["algo=iql", "preset=tiny", "algo.rnd_coef=0.1"])
    with pytest.raises(ValueError, match="takes no RND bonus"):
        check_algo(cfg.algo, cfg.online)


def test_spot_lambda_follows_the_maze_size():
    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        lam = {
            b: OmegaConf.select(compose("train", overrides=[f"benchmark={b}", "algo=spot"]), "algo.settings.lam")
            for b in ("pointmaze_umaze", "antmaze_medium", "pointmaze_large", "pointmaze_ultra", "fetch_reach")
        }
    assert lam == {"pointmaze_umaze": 0.25, "antmaze_medium": 0.05, "pointmaze_large": 0.025,
                   "pointmaze_ultra": 0.025, "fetch_reach": 0.05}


@pytest.mark.parametrize("benchmark", ["pointmaze_umaze", "pointmaze_medium", "pointmaze_large", "antmaze_large"])
def test_one_budget_and_discount_rule_for_every_offline_phase(benchmark):
    """The offline-to-online baselines' offline phase gets the updates of EGR-PO's offline stage on the maze, and
    their Q the discount of its V."""
    with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
        egrpo = compose("train", overrides=[f"benchmark={benchmark}", "preset=cpu", "algo=egrpo"])
        for name in algorithm_names():
            if algorithm(name).prior != "actions":
                continue
            cfg = compose("train", overrides=[f"benchmark={benchmark}", "preset=cpu", f"algo={name}"])
            assert cfg.offline_rl.updates == egrpo.pretrain.updates, name
            assert cfg.low_level.gamma == egrpo.value.gamma, name
    assert egrpo.pretrain.updates == {"pointmaze_umaze": 5000, "pointmaze_medium": 20000, "pointmaze_large": 120000,
                                      "antmaze_large": 40000}[benchmark]
    assert egrpo.value.gamma == (0.999 if benchmark == "pointmaze_large" else 0.99)
    assert egrpo.low_level.gamma == 0.99  # EGR-PO's own online SAC keeps 0.99
