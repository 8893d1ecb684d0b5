"""How often each policy's most likely action is the teacher's label on its demonstrations (a one-off).

    python runs/agreement.py --clone 2 gen5=runs/gen5/complete__seed2/final lost=runs/gen5/complete__seed2-lost/final

On 20,000 states drawn from runs/gen5/demonstrations-real.npz (seed 0): each LABEL=CHECKPOINT's agreement with
the labels and its share of each action, the agreement of every pair, and with --clone SEED that of a fresh
complete SARL policy cloned from all the demonstrations as training starts (10 epochs).
"""

import argparse

import numpy as np
import torch

from hybridnav.agents.imitation import Demonstrations, clone
from hybridnav.agents.policy import load_policy, make_policy


def most_likely(policy, x: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        return policy.get_distribution(x).distribution.probs.argmax(1).numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="LABEL=CHECKPOINT")
    parser.add_argument("--demonstrations", default="runs/gen5/demonstrations-real.npz")
    parser.add_argument("--clone", type=int, default=None, metavar="SEED")
    args = parser.parse_args()
    torch.set_num_threads(1)
    demos = Demonstrations.load(args.demonstrations)
    idx = np.random.default_rng(0).choice(len(demos.actions), 20000, replace=False)
    x, y = torch.as_tensor(demos.observations("complete")[idx]), demos.actions[idx]
    picks = {
        label: most_likely(load_policy(path)[0], x) for label, _, path in (c.partition("=") for c in args.checkpoints)
    }
    if args.clone is not None:
        torch.manual_seed(args.clone)
        policy = make_policy(x.shape[1], "sarl")
        clone(policy, demos, "complete", epochs=10, seed=args.clone)
        picks["clone"] = most_likely(policy, x)
    print("teacher: actions", np.round(np.bincount(y, minlength=6) / len(y), 3))
    for label, a in picks.items():
        print(f"{label}: agrees {np.mean(a == y):.3f}; actions {np.round(np.bincount(a, minlength=6) / len(a), 3)}")
    labels = list(picks)
    for i, first in enumerate(labels):
        for second in labels[i + 1 :]:
            print(f"{first} / {second}: agree {np.mean(picks[first] == picks[second]):.3f}")


if __name__ == "__main__":
    main()
