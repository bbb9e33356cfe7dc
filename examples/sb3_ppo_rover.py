"""Stable-Baselines3 PPO on ``rover-v0`` through SuperSuit (one policy shared by all rovers).

SuperSuit turns the PettingZoo adapter into one vector env whose entries are the rovers of
every copy, so SB3's single-agent PPO trains a shared policy. Install (torch is not a
spacemarl dependency; see examples/README.md)::

    python3 -m venv .venv-sb3
    .venv-sb3/bin/pip install -r requirements.lock -e .
    .venv-sb3/bin/pip install torch==2.13.0 stable-baselines3==2.9.2

Run::

    .venv-sb3/bin/python examples/sb3_ppo_rover.py --timesteps 20000

It prints the mean team objective (``info["objective"]`` at the end of an episode) of the
trained policy and of uniformly random actions over the same evaluation seeds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

from spacemarl.interop import make_parallel_env


def evaluate(policy: PPO | None, episodes: int, preset: str, seed: int) -> float:
    """Mean final team objective over ``episodes`` (``policy=None``: random actions)."""
    env = make_parallel_env("rover-v0", preset)
    rng = np.random.default_rng(seed)
    scores = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        objective = 0.0
        while env.agents:
            agents = list(env.agents)
            if policy is None:
                acts = rng.uniform(-1, 1, (len(agents), 2)).astype(np.float32)
            else:
                acts, _ = policy.predict(np.stack([obs[a] for a in agents]), deterministic=True)
            obs, _, _, _, infos = env.step(dict(zip(agents, acts, strict=True)))
            objective = float(infos[agents[0]]["objective"])
        scores.append(objective)
    return float(np.mean(scores))


def main() -> None:
    """Train, then evaluate the trained and a random policy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--preset", default="paper-fig4")
    parser.add_argument("--copies", type=int, default=4, help="environment copies")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    vec = ss.pettingzoo_env_to_vec_env_v1(make_parallel_env("rover-v0", args.preset))
    vec = ss.concat_vec_envs_v1(vec, args.copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit's SB3 vector env has no seed(): seed torch/NumPy here, not through the model
    set_random_seed(args.seed)
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=256, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    seconds = time.perf_counter() - start
    trained = evaluate(model, args.episodes, args.preset, seed=10_000)
    random = evaluate(None, args.episodes, args.preset, seed=10_000)
    print(
        f"rover-v0:{args.preset} PPO {args.timesteps} agent-steps in {seconds:.0f} s "
        f"({args.timesteps / seconds:.0f}/s); mean final objective over {args.episodes} "
        f"episodes: trained {trained:.3f}, random {random:.3f}"
    )


if __name__ == "__main__":
    main()
