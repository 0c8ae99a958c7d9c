"""Strip a checkpoint down to what `play` needs (actor weights and meta) and bundle it for a task.

python tools/bundle_policy.py CHECKPOINT TASK     # writes locomotion/policies/TASK.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.train.checkpoint import load_checkpoint, save_atomic

POLICIES = Path(__file__).resolve().parents[1] / "locomotion" / "policies"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("task")
    args = parser.parse_args()
    checkpoint = load_checkpoint(args.checkpoint)
    trained_on = checkpoint["meta"].task.name
    if trained_on != args.task:
        raise SystemExit(f"{args.checkpoint} was trained on {trained_on!r}, not {args.task!r}")
    slim = {key: checkpoint[key] for key in ("actor_state_dict", "iter", "meta")}
    save_atomic(slim, POLICIES / f"{args.task}.pt")
    print(f"wrote {POLICIES / f'{args.task}.pt'}")


if __name__ == "__main__":
    main()
