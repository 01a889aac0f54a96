"""An offline stage made of two stages' halves: V (with its target and optimiser) from one, pi_h from the other.

    python benchmarks/results/offline_quality/online_large/why_120k/swap.py \
        --value $R/large_g0.999_u120000 --policy $R/large_g0.999_u20000_diff --out $R/large_swap_v120k_pi20k

The test of what large's 120k stage gives online that its 20k stage does not: run EGR-PO online on each swapped
stage (``run_dir=<out>``, the default ``pretrain.updates``) and compare with the two stages it came from. The two
stages must be the same run but for their budget (same seed, benchmark, dataset, value and policy settings: the
settings ``egrpo-train`` checks before it loads a stage); the swapped stage counts as trained for the larger of the
two budgets, so ``egrpo-train`` loads it as it is. Its ``swap.json`` says where each half came from.
"""

import argparse
import json
import shutil
from pathlib import Path

from torchrl_egrpo.runs.checkpoint import CHECKPOINT, atomic_save, load_checkpoint
from torchrl_egrpo.runs.identity import check_same_offline_run


def load(run_dir: Path) -> dict:
    if not (run_dir / CHECKPOINT).exists():
        raise SystemExit(f"{run_dir} has no {CHECKPOINT}: not an offline stage's run directory")
    return load_checkpoint(run_dir / CHECKPOINT)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--value", type=Path, required=True, help="the stage whose V is kept")
    p.add_argument("--policy", type=Path, required=True, help="the stage whose pi_h is kept")
    p.add_argument("--out", type=Path, required=True, help="the swapped stage's run directory (must not exist)")
    args = p.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists: choose a new directory")
    value, policy = load(args.value), load(args.policy)
    config = dict(value["config"])
    config["pretrain"] = dict(config["pretrain"], updates=max(value["step"], policy["step"]))
    check_same_offline_run(args.policy, policy["config"], config)  # same stage settings but the budget
    swapped = {**value, "policy": policy["policy"], "policy_optim": policy["policy_optim"], "config": config}
    swapped["step"] = config["pretrain"]["updates"]
    args.out.mkdir(parents=True)
    atomic_save(swapped, args.out / CHECKPOINT)
    shutil.copy(args.value / "config.yaml", args.out / "config.yaml")
    provenance = {"value": str(args.value), "value_updates": value["step"], "policy": str(args.policy),
                  "policy_updates": policy["step"], "step": swapped["step"]}
    (args.out / "swap.json").write_text(json.dumps(provenance, indent=2))
    print(f"wrote {args.out}: V from {args.value} ({value['step']} updates), pi_h from {args.policy} "
          f"({policy['step']} updates)")


if __name__ == "__main__":
    main()
