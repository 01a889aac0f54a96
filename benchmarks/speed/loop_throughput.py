"""The online loop against its update bound: env steps/s of the real ``egrpo-train`` loop, and where the time goes.

    python benchmarks/speed/loop_throughput.py --benchmark pointmaze_umaze
    python benchmarks/speed/loop_throughput.py --benchmark antmaze_umaze --warmup 800

Runs ``egrpo-train`` in this process (the recipe's own code: env, collector,
hindsight buffer, learner, evaluation, checkpoints) at the cpu preset with an
offline stage of one update (``pretrain.updates=1``: the networks' sizes are the
preset's, their weights do not change the cost), timing each part of the loop.
Then, on the same buffer and learner, the **update bound**: ``learner.update``
on batches sampled from that buffer with no env at all, the same threads and
batch size. The loop's ratio is

    (loop env steps/s after the warm-up) / (bound updates/s / UTD)

so 1.0 means collection, evaluation and checkpoints cost nothing. The split
(updates, sampling, storing, collection with pi_h's share, evaluation,
checkpoints) is of the loop's wall time after the warm-up. Prints a table and
writes it as JSON with ``--out``. The dataset comes from the Minari store
(``MINARI_DATASETS_PATH``) and is generated there when missing.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_module

PARTS = ("update", "sample", "store", "evaluate", "checkpoint")


def _timed(loop, name: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            loop.seconds[name] += time.perf_counter() - t0

    return wrapper


def run_loop(overrides: list[str]) -> tuple[dict, object]:
    """Run egrpo-train with ``overrides``; returns the timings and the loop (its buffer and learner)."""
    import egrpo_recipes.train as train

    captured = {}

    class TimedLoop(train.TrainLoop):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.seconds = dict.fromkeys(PARTS, 0.0)
            self.learner.update = _timed(self, "update", self.learner.update)
            for name in ("sample", "store", "evaluate", "checkpoint"):
                setattr(self, name, _timed(self, name, getattr(self, name)))
            # waiting for an evaluation worker's rows counts as evaluation
            self.finished_rows = _timed(self, "evaluate", self.finished_rows)
            self.after_warmup = None  # (time, env steps, seconds so far) when updates start
            captured["loop"] = self

        def pi_h_seconds(self) -> float:  # nan: pi_h runs in the collector's worker process
            return self.subgoal_transform.query_seconds if self.subgoal_transform is not None else float("nan")

        def _step(self, data, updates_from, bar):
            super()._step(data, updates_from, bar)
            if self.after_warmup is None and self.learner.updates > 0:
                self.after_warmup = (time.perf_counter(), self.env_steps, dict(self.seconds), self.pi_h_seconds())

    train.TrainLoop, original = TimedLoop, train.TrainLoop
    try:
        with initialize_config_module("egrpo_recipes.conf", version_base="1.3"):
            cfg = compose("train", overrides=overrides)
        t0 = time.perf_counter()
        train.run(cfg)
        t_end = time.perf_counter()
    finally:
        train.TrainLoop = original
    loop = captured["loop"]
    if loop.after_warmup is None:
        raise SystemExit(f"no update in {loop.env_steps} env steps: raise --env-steps or lower --warmup")
    t_w, steps_w, seconds_w, pi_h_w = loop.after_warmup
    wall = t_end - t_w
    parts = {k: loop.seconds[k] - seconds_w[k] for k in PARTS}
    pi_h = loop.pi_h_seconds() - pi_h_w
    # env steps, pi_h, the collector's own work; with a multi-process collector, the wait for a worker's batch
    parts["collect"] = wall - sum(parts.values())
    steps = loop.env_steps - steps_w
    result = {
        "env_steps": loop.env_steps,
        "updates": loop.learner.updates,
        "measured_env_steps": steps,
        "measured_seconds": wall,
        "env_steps_per_s": steps / wall,
        "total_seconds": t_end - t0,
        "share": {k: v / wall for k, v in parts.items()},
        "pi_h_share": pi_h / wall,
        "utd": float(cfg.online.utd),
        "collector": str(cfg.online.collector),
        "evaluation": str(cfg.online.evaluation),
        "policy_lag": [r.get("policy_lag") for r in loop.rows[1:]],
    }
    return result, loop


def update_bound(loop, updates: int) -> float:
    """Updates/s of the loop's learner on batches from its buffer, with no env."""
    for _ in range(10):  # warm caches and allocator
        loop.learner.update(loop._sample())
    t0 = time.perf_counter()
    for _ in range(updates):
        loop.learner.update(loop._sample())
    return updates / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--benchmark", default="pointmaze_umaze")
    parser.add_argument("--algo", default="egrpo")
    parser.add_argument("--preset", default="cpu")
    parser.add_argument(
        "--env-steps", type=int, default=10000, help="the run (evaluation and checkpoints at the preset's cadence)"
    )
    parser.add_argument("--warmup", type=int, default=None, help="online.warmup_frames (default: the preset's)")
    parser.add_argument("--bound-updates", type=int, default=300)
    parser.add_argument(
        "--dataset-steps", type=int, help="generate a smaller dataset when it is missing (its size changes no cost)"
    )
    parser.add_argument("--out", type=Path, help="write the result as JSON here")
    parser.add_argument("overrides", nargs="*", help="more egrpo-train overrides, e.g. online.num_envs=4")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="loop-throughput-"))
    overrides = [
        f"benchmark={args.benchmark}", f"algo={args.algo}", f"preset={args.preset}", "seed=0", "progress=false",
        f"online.env_steps={args.env_steps}", "pretrain.updates=1", "pretrain.diagnose=false",
        f"run_dir={root / 'pretrain'}", f"train_dir={root / 'train'}",
        *([f"online.warmup_frames={args.warmup}"] if args.warmup is not None else []),
        *([f"dataset.num_steps={args.dataset_steps}"] if args.dataset_steps else []), *args.overrides,
    ]
    result, loop = run_loop(overrides)
    bound = update_bound(loop, args.bound_updates)
    result["bound_updates_per_s"] = bound
    result["ratio"] = result["env_steps_per_s"] / (bound / result["utd"])
    result["threads"] = torch.get_num_threads()
    result["command"] = " ".join(overrides)
    print(f"\n{args.benchmark} {args.algo} {args.preset}: {result['env_steps_per_s']:.1f} env steps/s in the loop, "
          f"bound {bound:.1f} updates/s (UTD {result['utd']}): ratio {result['ratio']:.2f}")
    print(f"time after the warm-up ({result['measured_seconds']:.1f} s, {result['measured_env_steps']} env steps):")
    for key, share in sorted(result["share"].items(), key=lambda kv: -kv[1]):
        print(f"  {key:<11} {share:6.1%}")
    print(f"  (pi_h, within collect: {result['pi_h_share']:.1%})")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    if not os.environ.get("KEEP"):  # KEEP=1 leaves the run directories for a look
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
