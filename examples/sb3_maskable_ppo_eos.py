"""sb3-contrib's MaskablePPO on ``eos-v0`` through SuperSuit, with the action masks.

Every EOS preset masks some action, so a maskless learner cannot train on it as it is (the
adapter rejects masked actions; ``invalid_action="resample"`` or ``"noop"`` is the other way).
``maskable_vec_env`` reads the masks SuperSuit forwards in its infos and answers
``action_masks()`` where MaskablePPO asks. Install (see examples/README.md)::

    python3 -m venv .venv-sb3
    .venv-sb3/bin/pip install -r requirements.lock -e .
    .venv-sb3/bin/pip install torch==2.13.0 stable-baselines3==2.9.2 sb3-contrib==2.9.2

Run::

    .venv-sb3/bin/python examples/sb3_maskable_ppo_eos.py --timesteps 20000

It prints the mean team episode return of the trained policy and of uniformly random allowed
actions over the same evaluation seeds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import supersuit as ss
from sb3_contrib import MaskablePPO
from stable_baselines3.common.utils import set_random_seed

from spacemarl.interop import make_parallel_env, maskable_vec_env


def evaluate(policy: MaskablePPO | None, episodes: int, args: argparse.Namespace) -> float:
    """Mean team return (summed over satellites) per episode; ``policy=None``: random."""
    env = make_parallel_env("eos-v0", args.preset, max_steps=args.max_steps)
    rng = np.random.default_rng(0)
    returns = []
    for episode in range(episodes):
        obs, infos = env.reset(seed=10_000 + episode)
        total = 0.0
        while env.agents:
            agents = list(env.agents)
            masks = np.stack([infos[a]["action_mask"] for a in agents]).astype(bool)
            if policy is None:
                acts = [int(rng.choice(np.flatnonzero(m))) for m in masks]
            else:
                batch = np.stack([obs[a] for a in agents])
                acts, _ = policy.predict(batch, action_masks=masks, deterministic=True)
            obs, rewards, _, _, infos = env.step(
                {a: int(x) for a, x in zip(agents, acts, strict=True)}
            )
            total += sum(rewards.values())
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    """Train, then evaluate the trained and a random policy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--preset", default="direct-3-heterogeneous")
    parser.add_argument("--max-steps", type=int, default=200, help="episode length")
    parser.add_argument("--copies", type=int, default=4, help="environment copies")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    par = make_parallel_env("eos-v0", args.preset, max_steps=args.max_steps)
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    vec = ss.concat_vec_envs_v1(vec, args.copies, num_cpus=0, base_class="stable_baselines3")
    vec = maskable_vec_env(vec)
    # SuperSuit's SB3 vector env has no seed(): seed torch/NumPy here, not through the model
    set_random_seed(args.seed)
    model = MaskablePPO("MlpPolicy", vec, n_steps=128, batch_size=256, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    seconds = time.perf_counter() - start
    trained = evaluate(model, args.episodes, args)
    random = evaluate(None, args.episodes, args)
    print(
        f"eos-v0:{args.preset} (max_steps {args.max_steps}) MaskablePPO {args.timesteps} "
        f"agent-steps in {seconds:.0f} s ({args.timesteps / seconds:.0f}/s); mean team return "
        f"over {args.episodes} episodes: trained {trained:.2f}, random {random:.2f}"
    )


if __name__ == "__main__":
    main()
