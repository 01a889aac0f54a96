"""How well the behaviour that made the AntMaze data does on the evaluation task itself.

    python benchmarks/studies/antmaze_ceiling.py --benchmark antmaze_umaze --episodes 10

The data's behaviour is the BFS waypoint planner driving the committed ant
controller (``torchrl_egrpo/data/antmaze.py``). Here it starts at the
evaluation start cell, heads for the evaluation goal, and gets the evaluation
horizon (700 steps on umaze, 1000 on medium and large). It runs once without
action noise and once with the datasets' N(0, 0.2^2). Each setting reports
success within 0.5 of the goal, the share of episodes failed with the ant
on its back, ``progress`` (the evaluation's metric: 1 minus
the closest approach over the start distance, in the maze's shortest-path
distance) and the median speed while the ant is on its feet. The learners see only
observations of this behaviour, so it tells how fast the ant must go for the
task to be solvable at all.
"""

from __future__ import annotations

import argparse
from types import SimpleNamespace

import numpy as np
from tqdm import tqdm

from torchrl_egrpo.data.controllers import DEFAULT_CONTROLLER, AntController
from torchrl_egrpo.data.pointmaze import WaypointController
from torchrl_egrpo.envs.ant import controller_input, torso_upside_down
from torchrl_egrpo.envs.antmaze import ANTMAZE_BENCHMARKS, make_antmaze_env
from torchrl_egrpo.envs.goal_env import MazeTaskWrapper, benchmark_layout, default_episode_steps
from torchrl_egrpo.evaluation import progress_from_distances


def run_episodes(benchmark: str, episodes: int, noise: float, controller: AntController, seed: int = 0) -> dict:
    layout = benchmark_layout(benchmark)
    task = layout.eval_tasks[0]
    steps = default_episode_steps(benchmark)
    env = MazeTaskWrapper(make_antmaze_env(layout.maze_map, ANTMAZE_BENCHMARKS[benchmark][1], steps), [task])
    rng = np.random.default_rng(seed)
    planner = WaypointController(layout, SimpleNamespace(waypoint_jitter=0.0), rng)
    goal_cell = layout.cell_index[tuple(task.goal)]
    successes, progress, speeds, starts, flips = [], [], [], [], []
    for ep in tqdm(range(episodes), desc=f"{benchmark} noise {noise}", unit="episode"):
        obs, _ = env.reset(seed=seed + ep)
        planner.reset()
        goal = obs["desired_goal"].copy()
        start = obs["achieved_goal"].copy()
        d0, reached, flipped, path = layout.geodesic_distance(start, goal), False, False, [start]
        walked = None
        for _ in range(steps):
            waypoint = np.array(planner.waypoint(*obs["achieved_goal"].tolist(), goal_cell, goal))
            a = controller.act(*controller_input(obs["observation"], waypoint))
            a = np.clip(a + rng.normal(0.0, noise, size=a.shape), -1.0, 1.0) if noise > 0 else a
            obs, _, terminated, truncated, info = env.step(a)
            path.append(obs["achieved_goal"].copy())
            if not flipped and torso_upside_down(obs["observation"]):
                flipped, walked = True, len(path)  # the steps before it landed on its back
            if info["success"][0]:
                reached = True
            if terminated or truncated:
                break
        successes.append(reached)
        flips.append(flipped and not reached)
        starts.append(float(d0))
        # the evaluation's own formula, on the maze distances of the whole path at once
        progress.append(float(progress_from_distances(d0, layout.geodesic_distance(np.array(path[1:]), goal), reached)))
        steps_walked = np.diff(np.array(path[:walked]), axis=0)  # while the ant was on its feet
        speeds.append(np.median(np.linalg.norm(steps_walked, axis=-1)) / env.unwrapped.ant_env.dt)
    env.close()
    return {
        "benchmark": benchmark,
        "noise": noise,
        "episodes": episodes,
        "horizon": steps,
        "start_goal_distance": float(np.mean(starts)),  # the start is jittered by the reset
        "success_rate": float(np.mean(successes)),
        "progress": float(np.mean(progress)),
        "median_speed": float(np.median(speeds)),
        "flipped": float(np.mean(flips)),  # episodes failed with the ant on its back at some point
    }


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--benchmark", action="append", choices=sorted(ANTMAZE_BENCHMARKS), help="repeatable")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--controller", default=str(DEFAULT_CONTROLLER))
    args = p.parse_args(argv)
    controller = AntController.load(args.controller)
    rows = [
        run_episodes(b, args.episodes, noise, controller)
        for b in (args.benchmark or ["antmaze_umaze"])
        for noise in (0.0, 0.2)
    ]
    print(
        "| benchmark | action noise | horizon | start-goal distance (m) | success | progress "
        "| median walking speed (m/s) | failed, on its back |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['benchmark']} | {r['noise']} | {r['horizon']} | {r['start_goal_distance']:.1f} "
            f"| {r['success_rate']:.2f} | {r['progress']:.2f} | {r['median_speed']:.2f} | {r['flipped']:.2f} |"
        )
    return rows


if __name__ == "__main__":
    main()
