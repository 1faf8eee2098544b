"""Ship a trained agent with the package: export it, measure it against LQR, record it in the manifest.

    python bench/ship_pretrained.py runs/ppo/best_model.zip
    python bench/ship_pretrained.py runs/sac/best_model.zip --episodes 100 --seed 0
    python bench/ship_pretrained.py runs/ppo_roa/best_model.zip --name ppo-roa   # a variant's config

Writes segway_gym/pretrained/<env_id>/<name>.npz (name: the algorithm's by default) and its entry in
segway_gym/pretrained/manifest.json (see segway_gym/rl/shipping.py).
"""

import argparse
import json

from segway_gym.rl.shipping import ship

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="an SB3 model .zip in its run folder")
    parser.add_argument("--algo")
    parser.add_argument("--name", help="the agent's name in the package (default: the algorithm's)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes of the reported figures")
    parser.add_argument("--seed", type=int, default=0, help="start-state seed of the reported figures")
    args = parser.parse_args()
    entry = ship(args.model, args.algo, args.episodes, args.seed, name=args.name)
    print(json.dumps({key: entry[key] for key in ("file", "figures", "check")}, indent=2))
