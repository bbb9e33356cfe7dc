"""Learner benchmarks: rover episodes/s against the lab code, CCEA generations/s and time split.

``episodes``: full rover episodes (reset + ``max_steps`` steps) of flat-MLP teams (8–10–2
sigmoid, one random team per episode), vmapped over a batch and jitted; the lab code of seed 000
runs about 5 ms per 20-step 3-rover episode in Python (SPEC), i.e. 200 episodes/s.

``ccea``: generations/s of one CCEA run (jitted ``lax.scan`` over generations) at a
reproduction's size, and where a generation's time goes, by timing the same work in parts:

- ``env``: the generation's episodes (population × episodes per team, plus the champion's
  evaluation episodes) with constant actions — the environment alone;
- ``rollouts``: the same episodes with the networks acting — environment + policy;
- ``generation``: the whole generation (rollouts, credit, selection, mutation).

``policy = rollouts − env`` and ``learner = generation − rollouts``. Medians over repeats;
every part is compiled before it is timed.

Command line::

    python -m spacemarl.bench_ccea --preset paper-fig4 --population 20
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.ccea import CCEA, CCEAConfig
from spacemarl.algos.common.rollout import run_episode
from spacemarl.bench import format_rate, machine_header, save_result
from spacemarl.core.registry import make

LAB_EPISODES_PER_S = 200.0  # SPEC: about 5 ms per 20-step 3-rover episode (Python lab code)


def _median_seconds(fn: Callable[[Any], Any], arg_for: Callable[[int], Any], repeats: int) -> float:
    """Compile + run once, then the median wall-clock seconds of ``repeats`` timed calls."""
    jax.block_until_ready(fn(arg_for(0)))
    seconds = []
    for r in range(repeats):
        arg = arg_for(r + 1)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(arg))
        seconds.append(time.perf_counter() - t0)
    return statistics.median(seconds)


def bench_episodes(
    batches: Sequence[int] = (1, 1024, 8192),
    n_rovers: int = 3,
    max_steps: int = 20,
    repeats: int = 5,
    preset: str = "random",
) -> dict[str, Any]:
    """Rover episodes/s of MLP teams at each batch size, with the ratio to the lab code.

    Returns:
        ``rows``: one dict per batch (``batch``, ``episodes_per_s``, ``ratio_to_lab``,
        ``seconds``) plus the setting and the machine header.
    """
    env, params = make("rover-v0", preset, n_rovers=n_rovers, max_steps=max_steps)
    algo = CCEA(env, CCEAConfig(population_size=2))
    n_params = algo.network.num_params
    rows = []
    for batch in batches:

        def episodes(key: jax.Array, b: int = batch) -> jax.Array:
            k_team, k_ep = jax.random.split(key)
            teams = jax.random.normal(k_team, (b, env.num_agents, n_params))
            keys = jax.random.split(k_ep, b)
            result = jax.vmap(lambda t, k: run_episode(env, params, algo.team_policy(t), k))(
                teams, keys
            )
            return result.info.objective

        seconds = _median_seconds(jax.jit(episodes), jax.random.PRNGKey, repeats)
        rate = batch / seconds
        rows.append(
            {
                "batch": batch,
                "episodes_per_s": rate,
                "ratio_to_lab": rate / LAB_EPISODES_PER_S,
                "seconds": seconds,
            }
        )
    return {
        "kind": "spacemarl.bench_episodes",
        "setting": {"preset": preset, "n_rovers": n_rovers, "max_steps": max_steps},
        "lab_episodes_per_s": LAB_EPISODES_PER_S,
        "rows": rows,
        "machine": machine_header(),
    }


def bench_ccea(
    preset: str = "paper-fig4",
    population: int = 20,
    seeds: int = 1,
    generations: int = 10,
    repeats: int = 3,
    eval_episodes: int = 4,
    reward: str = "difference",
) -> dict[str, Any]:
    """CCEA generations/s at one size and the environment / policy / learner time split.

    ``seeds`` CCEA runs are vmapped as in the reproductions; every timing covers
    ``generations`` generations (one jitted scan).
    """
    env, params = make("rover-v0", preset, reward=reward)
    config = CCEAConfig(population_size=population, eval_episodes=eval_episodes)
    algo = CCEA(env, config)
    n = env.num_agents
    per_generation = population * config.episodes_per_team + eval_episodes
    episodes = per_generation * generations * seeds

    def state_for(r: int) -> Any:
        keys = jax.random.split(jax.random.PRNGKey(r), seeds)
        return jax.vmap(algo.init, in_axes=(0, None))(keys, params)

    generation_s = _median_seconds(
        jax.jit(jax.vmap(lambda s: algo._run(s, generations)[1].champion_objective)),
        state_for,
        repeats,
    )

    def constant_policy(team: jax.Array) -> Callable[[jax.Array, jax.Array], jax.Array]:
        return lambda obs, k: jnp.full((n, 2), 0.5) + 0.0 * team[:, :2]

    def rollouts(key: jax.Array, act: bool) -> jax.Array:
        """The generations' episodes in the learner's structure: a scan over generations of
        (seeds × population) episodes, then (seeds × evaluation) episodes."""

        def play(k: jax.Array, count: int) -> jax.Array:
            k_team, k_ep = jax.random.split(k)
            teams = jax.random.normal(k_team, (count, n, algo.network.num_params))
            policy = algo.team_policy if act else constant_policy
            return jax.vmap(lambda t, kk: run_episode(env, params, policy(t), kk).info.objective)(
                teams, jax.random.split(k_ep, count)
            )

        def body(carry: jax.Array, k: jax.Array) -> tuple[jax.Array, None]:
            k_pop, k_eval = jax.random.split(k)
            pop = play(k_pop, seeds * population * config.episodes_per_team)
            champion = play(k_eval, seeds * eval_episodes)
            return carry + pop.sum() + champion.sum(), None

        total, _ = jax.lax.scan(body, jnp.float32(0), jax.random.split(key, generations))
        return total

    rollout_s = _median_seconds(jax.jit(lambda k: rollouts(k, True)), jax.random.PRNGKey, repeats)
    env_s = _median_seconds(jax.jit(lambda k: rollouts(k, False)), jax.random.PRNGKey, repeats)
    split = {
        "env": env_s / generation_s,
        "policy": max(rollout_s - env_s, 0.0) / generation_s,
        "learner": max(generation_s - rollout_s, 0.0) / generation_s,
    }
    return {
        "kind": "spacemarl.bench_ccea",
        "setting": {
            "preset": preset,
            "reward": reward,
            "n_rovers": n,
            "max_steps": env.max_steps,
            "population": population,
            "seeds": seeds,
            "eval_episodes": eval_episodes,
            "generations_timed": generations,
        },
        "generations_per_s": generations * seeds / generation_s,
        "episodes_per_s": episodes / generation_s,
        "seconds": {"generations": generation_s, "rollouts": rollout_s, "env": env_s},
        "time_split": split,
        "machine": machine_header(),
    }


def format_report(episodes: dict[str, Any], ccea: dict[str, Any]) -> str:
    """A plain-text table of both benchmarks."""
    s = episodes["setting"]
    lines = [
        f"rover episodes ({s['n_rovers']} rovers, {s['max_steps']} steps, MLP 8-10-2 teams); "
        f"lab code ≈ {LAB_EPISODES_PER_S:.0f} episodes/s",
        f"{'batch':>8} {'episodes/s':>12} {'× lab':>8}",
    ]
    for row in episodes["rows"]:
        lines.append(
            f"{row['batch']:>8} {format_rate(row['episodes_per_s']):>12} "
            f"{row['ratio_to_lab']:>8.0f}"
        )
    c, split = ccea["setting"], ccea["time_split"]
    lines += [
        "",
        f"CCEA on {c['preset']} ({c['n_rovers']} rovers, T = {c['max_steps']}, population "
        f"{c['population']}, {c['seeds']} seed(s) vmapped, reward {c['reward']}):",
        f"  {ccea['generations_per_s']:.2f} generations/s, "
        f"{format_rate(ccea['episodes_per_s'])} episodes/s inside the learner",
        f"  time split: env {100 * split['env']:.0f} %, policy {100 * split['policy']:.0f} %, "
        f"learner (credit is in env; selection, mutation, bookkeeping) "
        f"{100 * split['learner']:.0f} %",
    ]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``spacemarl bench ccea`` (and ``python -m spacemarl.bench_ccea``)."""
    parser.add_argument("--preset", default="paper-fig4", help="rover preset of the CCEA run")
    parser.add_argument("--population", type=int, default=20, help="networks per rover")
    parser.add_argument("--seeds", type=int, default=8, help="CCEA runs vmapped")
    parser.add_argument("--generations", type=int, default=10, help="generations per timing")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (median)")
    parser.add_argument("--batches", default="1,1024,8192", help="episode batch sizes")
    parser.add_argument("--results", default="benchmarks/results", help="JSON output folder")


def run_from_args(args: argparse.Namespace) -> int:
    """Run both benchmarks with parsed options, print the table, save the JSON."""
    batches = tuple(int(b) for b in args.batches.split(","))
    episodes = bench_episodes(batches, repeats=max(args.repeats, 3))
    ccea = bench_ccea(args.preset, args.population, args.seeds, args.generations, args.repeats)
    print(format_report(episodes, ccea))
    result = {"kind": "spacemarl.bench_learner", "episodes": episodes, "ccea": ccea}
    print(f"saved: {save_result(result, args.results, name='bench_ccea')}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacemarl.bench_ccea``."""
    parser = argparse.ArgumentParser(prog="spacemarl bench ccea", description=__doc__)
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
