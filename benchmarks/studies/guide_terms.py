"""How much the guiding critic can move the actor: r_g, Q_g's fit and the two terms' action gradients.

    python benchmarks/studies/guide_terms.py runs/train/pointmaze_medium__egrpo__cpu__seed*/ --out guide_terms.csv

EGR-PO's actor maximises ``min Q(s, a, g) + c * Q_g(s, a_b, g_b)`` (paper Sec. 4.2). Whether Q_g
changes what the actor learns depends on how large its pull is next to Q's. For each run this
loads the last checkpoint (learner and replay buffer, ``egrpo_recipes.train.load_run``), draws
``--batches`` hindsight batches as training does, and reports:

* r_g: mean, standard deviation and share of |r_g| > 0.1 (the exploration reward R_g, Sec. 4.2);
* Q_g's fit on the behaviour subgoal: MSE against r_g and R^2 = 1 - MSE / Var(r_g);
* Q_g on the relabelled goal instead (``algo.guide_goal=relabelled``), for comparison;
* the actor's two terms: the mean norm of d min Q / d a at a ~ pi(.|s, g) and of
  c * d Q_g / d a at a_b (their ratio says which one steers the actor), and c itself.

Writes a CSV (one row per run) and prints a table.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch
from egrpo_recipes.checks import num_prior
from egrpo_recipes.replay import make_buffer
from egrpo_recipes.train import load_run

from torchrl_egrpo.runs.checkpoint import CHECKPOINT, load_checkpoint

FIELDS = [
    "run", "updates", "guide_coef", "r_g_mean", "r_g_std", "r_g_share_above_0.1",
    "q_g_mse", "q_g_r2", "q_g_r2_relabelled_goal", "grad_q_norm", "grad_guide_norm", "guide_to_q_ratio",
]


def guide_terms(path: Path, batches: int, seed: int) -> dict:
    run = load_run(path)
    loss = run.learner.loss
    if not hasattr(loss, "guide_network"):
        raise ValueError(f"{path} has no guiding critic (algo {run.cfg.algo.name})")
    state = load_checkpoint(path / CHECKPOINT)
    cfg = run.cfg
    buffer = make_buffer(
        cfg.online, cfg.hindsight, threshold=cfg.benchmark.goal_threshold, num_prior=num_prior(cfg.online, cfg.algo),
        generator=torch.Generator().manual_seed(seed),
    )
    buffer.load_state_dict(state["buffer"])
    torch.manual_seed(seed)
    sums: dict[str, float] = {}
    for _ in range(batches):
        batch = buffer.sample()
        r = batch.get(("next", "guide_reward")).squeeze(-1)
        with torch.no_grad():
            pred = loss._guide_value(batch, loss.guide_network_params)
            wrong = batch.clone()
            wrong.set(buffer.behavior_goal_key, batch.get(buffer.goal_key))
            pred_wrong = loss._guide_value(wrong, loss.guide_network_params)
        var = r.var().clamp_min(1e-12)
        # the two terms' pulls on the action: gradients w.r.t. the action itself, not the actor's weights
        action, _ = loss.actor_rsample(batch)
        action = action.detach().requires_grad_()
        min_q = loss.critic_values(batch, action, loss.qvalue_network_params).min(0)[0]
        (grad_q,) = torch.autograd.grad(min_q.sum(), action)
        a_b = loss.behavior_action(batch).detach().requires_grad_()
        guide = loss.guide_coef * loss._guide_value(batch, loss.guide_network_params, a_b)
        (grad_g,) = torch.autograd.grad(guide.sum(), a_b)
        for key, value in {
            "r_g_mean": r.mean(),
            "r_g_std": r.std(),
            "r_g_share_above_0.1": (r.abs() > 0.1).float().mean(),
            "q_g_mse": (pred - r).pow(2).mean(),
            "q_g_r2": 1 - (pred - r).pow(2).mean() / var,
            "q_g_r2_relabelled_goal": 1 - (pred_wrong - r).pow(2).mean() / var,
            "grad_q_norm": grad_q.norm(dim=-1).mean(),
            "grad_guide_norm": grad_g.norm(dim=-1).mean(),
        }.items():
            sums[key] = sums.get(key, 0.0) + float(value) / batches
    sums["guide_to_q_ratio"] = sums["grad_guide_norm"] / max(sums["grad_q_norm"], 1e-12)
    return {"run": path.name, "updates": run.learner.updates, "guide_coef": loss.guide_coef, **sums}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="egrpo-train run directories (with a guiding critic)")
    p.add_argument("--batches", type=int, default=8, help="hindsight batches per run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("guide_terms.csv"))
    args = p.parse_args(argv)
    rows = [guide_terms(path, args.batches, args.seed) for path in args.runs]
    with open(args.out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    print("| " + " | ".join(FIELDS) + " |")
    print("|" + " --- |" * len(FIELDS))
    for row in rows:
        print("| " + " | ".join(f"{row[k]:.3g}" if isinstance(row[k], float) else str(row[k]) for k in FIELDS) + " |")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
