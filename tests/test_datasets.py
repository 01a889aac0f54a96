import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from torchrl_egrpo.data.datasets import (
    DatasetError,
    DatasetNotFoundError,
    check_dataset_matches,
    dataset_path,
    drop_short_episodes,
    episode_bounds,
    load_observations,
    load_transitions,
    read_generator_metadata,
    save_minari_dataset,
    stitch_continuations,
    validate_transitions,
)
from torchrl_egrpo.data.goal_sampling import GoalConditionedDataset
from torchrl_egrpo.data.pointmaze import PointMazeDataConfig, generate_pointmaze_episodes


def test_round_trip_values(umaze_tiny):
    """Loaded transitions equal the generated arrays (guards against all-zero loads)."""
    dataset_id, cfg, episodes = umaze_tiny
    td = load_transitions(dataset_id, with_actions=True)
    assert td.shape[0] == sum(len(ep.rewards) for ep in episodes)
    ep0 = episodes[0]
    n0 = len(ep0.rewards)
    np.testing.assert_allclose(td["observation"][:n0].numpy(), ep0.observations["observation"][:-1], rtol=1e-6)
    np.testing.assert_allclose(td["next", "observation"][:n0].numpy(), ep0.observations["observation"][1:], rtol=1e-6)
    np.testing.assert_allclose(td["action"][:n0].numpy(), ep0.actions)
    assert td["observation"].dtype == torch.float32
    assert td["next", "truncated"][n0 - 1].item() and not td["next", "truncated"][: n0 - 1].any()
    assert torch.equal(torch.unique(td["episode"]), torch.arange(len(episodes)))
    meta = read_generator_metadata(dataset_id)
    assert meta["seed"] == cfg.seed and meta["maze_map"] == cfg.layout().maze_map and "code_version" in meta


def test_observation_path_hides_actions_and_rewards(umaze_tiny):
    dataset_id, _, _ = umaze_tiny
    td = load_observations(dataset_id)
    keys = set(td.keys(include_nested=True, leaves_only=True))
    assert "action" not in keys and ("next", "reward") not in keys and "reward" not in keys
    gcd = GoalConditionedDataset(td, subgoal_steps=25)
    for batch in (gcd.sample_value(64), gcd.sample_high_level(64)):
        assert "action" not in batch.keys(include_nested=True)
    # the only reward in a value batch is the hindsight goal reward, a function of states
    v = gcd.sample_value(64)
    assert set(v["next", "reward"].unique().tolist()) <= {-1.0, 0.0}


def test_unknown_id_names_the_command():
    with pytest.raises(
        DatasetNotFoundError, match=r"egrpo-data benchmark=pointmaze_medium dataset.variant=play preset=cpu"
    ):
        load_observations("egrpo/pointmaze/medium-play-cpu-v0")
    with pytest.raises(DatasetNotFoundError, match="minari download D4RL/pointmaze/large-v2"):
        load_observations("D4RL/pointmaze/large-v2")


def test_malformed_dataset(umaze_tiny, minari_root):
    dataset_id, _, _ = umaze_tiny
    broken = "egrpo/pointmaze/umaze-play-tiny-v0"
    shutil.copytree(dataset_path(dataset_id), dataset_path(broken))
    (dataset_path(broken) / "data" / "main_data.hdf5").write_bytes(b"not an hdf5 file")
    with pytest.raises(DatasetError, match="umaze-play-tiny-v0"):
        load_observations(broken)
    shutil.rmtree(dataset_path(broken))


def test_dimension_mismatch(umaze_tiny):
    dataset_id, _, _ = umaze_tiny
    with pytest.raises(DatasetError, match=r"'observation' has size 4 in the dataset but 29 in the env"):
        load_observations(dataset_id, expected_dims={"observation": 29, "achieved_goal": 2})
    import gymnasium as gym

    space = gym.spaces.Dict({"observation": gym.spaces.Box(-1, 1, (4,)), "achieved_goal": gym.spaces.Box(-1, 1, (3,))})
    td = load_observations(dataset_id)
    with pytest.raises(DatasetError, match="achieved_goal"):
        check_dataset_matches(td, space)


def test_degenerate_and_nan_data(synthetic):
    with pytest.raises(DatasetError, match="empty"):
        validate_transitions(synthetic([3])[:0])
    with pytest.raises(DatasetError, match=r"1 episode\(s\) with fewer than 2 transitions \(episode ids \[1\]\)"):
        validate_transitions(synthetic([4, 1, 5]))
    td = synthetic([4, 5])
    td["observation"][2, 1] = float("nan")
    with pytest.raises(DatasetError, match="1 non-finite.*'observation'"):
        validate_transitions(td)


def test_nan_dataset_on_disk_is_rejected():
    cfg = PointMazeDataConfig(maze="umaze", num_steps=600, episode_length=300, show_progress=False)
    episodes, stats, env = generate_pointmaze_episodes(cfg)
    episodes[1].observations["observation"][5, 2] = np.nan
    dataset_id = "egrpo/pointmaze/umaze-play-cpu-v0"
    save_minari_dataset(
        dataset_id, episodes, env, generator_metadata={}, description="nan", algorithm_name="t", overwrite=True
    )
    with pytest.raises(DatasetError, match="non-finite"):
        load_observations(dataset_id)
    with pytest.raises(FileExistsError):
        save_minari_dataset(dataset_id, episodes, env, generator_metadata={}, description="nan", algorithm_name="t")
    shutil.rmtree(dataset_path(dataset_id))


def test_making_a_dataset_asks_nothing_of_the_user(recwarn):
    """Minari's reminders (an author e-mail, an evaluation env) and gymnasium-robotics' Adroit notice name
    nothing a user of ours should change: none of them reaches the output."""
    cfg = PointMazeDataConfig(maze="umaze", num_steps=600, episode_length=300, show_progress=False)
    episodes, _, env = generate_pointmaze_episodes(cfg)
    dataset_id = "egrpo/pointmaze/umaze-quiet-cpu-v0"
    save_minari_dataset(dataset_id, episodes, env, generator_metadata={}, description="q", algorithm_name="t",
                        overwrite=True)
    shutil.rmtree(dataset_path(dataset_id))
    assert not [w for w in recwarn if "minari" in w.filename], [str(w.message) for w in recwarn]
    out = subprocess.run([sys.executable, "-c", "import torchrl_egrpo, gymnasium_robotics"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "AdroitHand" not in out.stderr, out.stderr


def test_flat_observation_schema_needs_goal_dims():
    """Datasets without dict observations: the goal is a slice of the observation."""
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    rng = np.random.default_rng(0)
    eps = []
    for i in range(2):
        obs = rng.normal(size=(11, 5))
        eps.append(
            EpisodeBuffer(
                id=i,
                observations=obs,
                actions=rng.normal(size=(10, 2)),
                rewards=np.zeros(10),
                terminations=np.zeros(10, bool),
                truncations=np.r_[np.zeros(9, bool), True],
                infos={},
            )
        )
    dataset_id = "test/flat/obs-v0"
    import minari

    minari.create_dataset_from_buffers(
        dataset_id,
        eps,
        observation_space=gym.spaces.Box(-np.inf, np.inf, (5,)),
        action_space=gym.spaces.Box(-1, 1, (2,)),
        data_format="hdf5",
    )
    with pytest.raises(DatasetError, match="goal_dims"):
        load_observations(dataset_id)
    td = load_observations(dataset_id, goal_dims=[0, 1])
    np.testing.assert_allclose(td["achieved_goal"][:10].numpy(), eps[0].observations[:-1, :2], rtol=1e-6)
    shutil.rmtree(dataset_path(dataset_id))


FIXTURES = Path(__file__).parent / "fixtures" / "minari"
D4RL_ID = "D4RL/pointmaze/umaze-v2"


@pytest.fixture(scope="module")
def d4rl_umaze(minari_root):
    """A D4RL-schema dataset written by Minari's DataCollector (tests/fixtures/make_d4rl_pointmaze.py)."""
    src = FIXTURES / D4RL_ID
    dst = Path(minari_root) / D4RL_ID
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    for meta in ("D4RL/namespace_metadata.json", "D4RL/pointmaze/namespace_metadata.json"):
        shutil.copy(FIXTURES / meta, Path(minari_root) / meta)
    return D4RL_ID


def test_d4rl_schema_with_single_transition_episodes_loads(d4rl_umaze, capsys):
    import minari

    raw = [len(ep.rewards) for ep in minari.load_dataset(d4rl_umaze).iterate_episodes()]
    assert raw.count(1) >= 3  # the schema's one-transition episodes (a new goal in the agent's own cell)
    for with_actions in (False, True):
        td = load_transitions(d4rl_umaze, with_actions=with_actions, expected_dims={"observation": 4})
        out = capsys.readouterr().out
        assert f"{raw.count(1)} of {len(raw)} episodes have fewer than 2 transitions" in out
        assert td.shape[0] == sum(raw)  # every one of them continued its neighbours: joined, none dropped
        assert ("action" in td.keys()) == with_actions
        starts, lengths = episode_bounds(td["episode"])
        assert (lengths >= 2).all() and lengths.numel() < len(raw)
        # inside an episode the trajectory is continuous; only its last step may be done
        same = td["episode"][1:] == td["episode"][:-1]
        assert torch.equal(td["next", "observation"][:-1][same], td["observation"][1:][same])
        assert not td["next", "done"][:-1][same].any()


def test_short_episodes_are_stitched_when_continued_and_dropped_otherwise(synthetic):
    td = synthetic([4, 1, 5, 1, 3])  # synthetic episodes never continue each other (states jump)
    for key in ("terminated", "truncated", "done"):  # make_synthetic shares one tensor among the three
        td["next", key] = td["next", key].clone()
    # make the one-step episode 1 continue episode 0 (a truncated cut, no reset)
    td["next", "truncated"][3] = True
    td["next", "done"][3] = True
    td["observation"][4] = td["next", "observation"][3]
    td["achieved_goal"][4] = td["next", "achieved_goal"][3]
    stitched, joined = stitch_continuations(td)
    assert joined == 1 and torch.equal(stitched["episode"][:5], torch.zeros(5, dtype=torch.long))
    assert not stitched["next", "done"][3].item()
    kept, episodes, rows = drop_short_episodes(stitched)
    assert (episodes, rows) == (1, 1) and kept.shape[0] == td.shape[0] - 1  # episode 3 had no continuation
    # a termination is not a cut to join
    td["next", "terminated"][3] = True
    assert stitch_continuations(td)[1] == 0
    # nothing usable left
    assert drop_short_episodes(synthetic([1, 1]))[0].shape[0] == 0


def test_the_offline_stage_trains_on_a_d4rl_schema_dataset(d4rl_umaze, tmp_path):
    from conftest import run_app

    out = run_app(
        "egrpo_recipes.pretrain",
        "benchmark=pointmaze_umaze",
        "preset=tiny",
        "progress=false",
        f"dataset.id={d4rl_umaze}",
        f"run_dir={tmp_path}",
        "pretrain.updates=50",
        "pretrain.diag_pairs=200",
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "episodes have fewer than 2 transitions" in out.stdout
    assert (tmp_path / "checkpoint.pt").exists() and (tmp_path / "diagnostics.json").exists()
