"""Replay cost against the number of stored rows: does the online loop slow down as its buffer grows?

    python benchmarks/buffer_scaling.py                 # 10k, 100k and 1M rows

Fills a :class:`StepHindsightReplayBuffer` (the cpu preset's layout: 8 envs x 20
steps per write, episodes of 300 steps, PointMaze-sized rows with the keys
``egrpo-train`` stores) to each size, then times what one collected batch costs
the loop: one write, then the first sample after it (which rebuilds the
episode-end cache over the whole storage) and 159 more samples of 256 rows
(UTD 1). Prints milliseconds per write, per cache rebuild and per sample.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict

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
    )  # fmt: skip


def measure(rows: int, samples: int = 160) -> dict:
    rb = StepHindsightReplayBuffer(
        storage=FilledRowsStorage(rows), batch_size=256, threshold=0.5, num_envs=ENVS, steps=STEPS,
        generator=torch.Generator().manual_seed(0),
    )  # fmt: skip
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
            "sample_ms": 1e3 * (t3 - t2) / (samples - 1)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, nargs="+", default=[10_080, 100_160, 1_000_000])
    args = parser.parse_args()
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
