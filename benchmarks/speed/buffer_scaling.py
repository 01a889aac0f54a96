"""Replay cost against the number of stored rows: does the online loop slow down as its buffer grows?

    python benchmarks/speed/buffer_scaling.py                 # 10k, 100k and 1M rows
    python benchmarks/speed/buffer_scaling.py --draw          # one draw against torchrl's HER draw, side by side

Fills a :class:`StepHindsightReplayBuffer` (the cpu preset's layout: 8 envs x 20
steps per write, episodes of 300 steps, PointMaze-sized rows with the keys
``egrpo-train`` stores) to each size, then times what one collected batch costs
the loop: one write, then the first sample after it (which rebuilds the
episode-end cache over the whole storage) and 159 more samples of 256 rows
(UTD 1). Prints milliseconds per write, per cache rebuild and per sample.

``--draw``: milliseconds per 256-row draw at 20k rows (one thread), the buffer's own
draw (``_sample``) against its reference (torchrl's ``HERReplayBuffer._sample``, which
gathers every key of the goal-source rows, then the whole batch scored), in interleaved
windows (``_timing.interleaved_samples``); the two give identical batches (tests/test_hindsight.py).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from _timing import interleaved_samples, window_ratios
from tensordict import TensorDict
from torchrl.data import HERReplayBuffer

from torchrl_egrpo.data.hindsight import FilledRowsStorage, StepHindsightReplayBuffer

ENVS, STEPS, EPISODE = 8, 20, 300


def batch(write: int) -> TensorDict:
    t = torch.arange(write * STEPS, (write + 1) * STEPS).expand(ENVS, STEPS)
    done = ((t + 1) % EPISODE == 0).unsqueeze(-1)
    obs = torch.randn(ENVS, STEPS, 4)
    goal = torch.randn(ENVS, STEPS, 2)
    return TensorDict(
        {
            "observation": obs, "action": torch.rand(ENVS, STEPS, 2), "subgoal": goal, "desired_goal": goal.clone(),
            "next": {"observation": obs + 0.01, "achieved_goal": obs[..., :2] + 0.01, "reward": torch.zeros(ENVS, STEPS, 1),
                     "done": done, "terminated": torch.zeros_like(done), "truncated": done.clone(),
                     "guide_reward": torch.zeros(ENVS, STEPS, 1), "success": torch.zeros_like(done)},
        },
        batch_size=[ENVS, STEPS],
    )


def measure(rows: int, samples: int = 160) -> dict:
    rb = StepHindsightReplayBuffer(
        storage=FilledRowsStorage(rows), batch_size=256, threshold=0.5, num_envs=ENVS, steps=STEPS,
        generator=torch.Generator().manual_seed(0),
    )
    writes = rows // (ENVS * STEPS)
    template = batch(0)
    for w in range(writes):  # fill (the contents do not change the cost; the done pattern does)
        data = template.clone()
        ends = ((torch.arange(w * STEPS, (w + 1) * STEPS) + 1) % EPISODE == 0).view(1, STEPS, 1)
        data["next", "done"] = ends.expand(ENVS, STEPS, 1).clone()
        rb.extend(data)
    rb.sample()
    t0 = time.perf_counter()
    rb.extend(batch(writes))
    t1 = time.perf_counter()
    rb.sample()  # rebuilds the episode ends over the storage
    t2 = time.perf_counter()
    for _ in range(samples - 1):
        rb.sample()
    t3 = time.perf_counter()
    return {"rows": len(rb), "write_ms": 1e3 * (t1 - t0), "first_sample_ms": 1e3 * (t2 - t1),
            "sample_ms": 1e3 * (t3 - t2) / (samples - 1)}


def her_draw(rb: StepHindsightReplayBuffer) -> TensorDict:
    """The reference draw: torchrl's HER draw, then every row scored against its goal."""
    data, _ = HERReplayBuffer._sample(rb, rb._batch_size)
    with data.unlock_():
        goal = data.get(rb.goal_key)
        data.set(("next", rb.goal_key), goal)
        success = rb._success(data)
        data.set(("next", "reward"), success.float() - 1.0)
        data.set(("next", "terminated"), success)
        data.set(("next", "done"), success | data.get(("next", "truncated")))
    return data


def compare_draws(rows: int = 20_000, n: int = 200, windows: int = 7) -> None:
    torch.set_num_threads(1)
    rb = StepHindsightReplayBuffer(
        storage=FilledRowsStorage(1_000_000 // (ENVS * STEPS) * ENVS * STEPS), batch_size=256, threshold=0.5,
        num_envs=ENVS, steps=STEPS, generator=torch.Generator().manual_seed(0),
    )
    for w in range(rows // (ENVS * STEPS)):
        rb.extend(batch(w))
    draws = {"her_draw": lambda: her_draw(rb), "draw": lambda: rb._sample(rb._batch_size), "sample": rb.sample}
    samples = interleaved_samples(draws, n, windows)
    ms = {k: 1e3 / statistics.median(v) for k, v in samples.items()}
    ratio = window_ratios(samples, "her_draw")["draw"]
    print(f"{len(rb)} rows, 256-row draws, 1 thread, {windows} interleaved windows of {n}:")
    print(
        f"  torchrl's HER draw {ms['her_draw']:.2f} ms, this buffer's draw {ms['draw']:.2f} ms ({ratio:.2f}x the draws/s)"
    )
    print(f"  sample() (the draw + ReplayBuffer.sample's own work, what the loop calls): {ms['sample']:.2f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, nargs="+", default=[10_080, 100_160, 1_000_000])
    parser.add_argument("--draw", action="store_true", help="the draw against torchrl's HER draw")
    args = parser.parse_args()
    if args.draw:
        return compare_draws()
    print(
        f"{'rows':>9} {'write ms':>9} {'1st sample ms':>14} {'sample ms':>10}   per collected batch (1 write + 160 samples)"
    )
    for rows in args.rows:
        rows = rows // (ENVS * STEPS) * ENVS * STEPS
        m = measure(rows)
        per_batch = m["write_ms"] + m["first_sample_ms"] + 159 * m["sample_ms"]
        print(
            f"{m['rows']:>9} {m['write_ms']:>9.2f} {m['first_sample_ms']:>14.2f} {m['sample_ms']:>10.2f}   {per_batch:8.0f} ms"
        )


if __name__ == "__main__":
    main()
