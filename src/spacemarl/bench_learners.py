"""Training throughput of A2C and DQN on an EOS scenario: team env-steps per second.

Protocol: build the learner on the preset, initialise ``seeds`` runs (vmapped), compile and run
``updates`` updates once (warm-up), then time ``repeats`` further calls of the same jitted,
vmapped ``_run`` from the state the previous call left, each ending in ``block_until_ready``.
A call collects ``seeds · updates · num_envs · steps`` team transitions (``steps`` = A2C's
``rollout_length`` or DQN's ``steps_per_update``), each followed by the learner's gradient
steps — so the rate includes acting, environment steps, replay and learning.
``env_steps_per_s`` is the median over repeats; ``agent_steps_per_s`` multiplies it by the team
size. Two configurations per learner: ``seed`` (seed 001's networks and hyper-parameters:
A2C 1024 ReLU → 512 tanh with 16 envs × 5 steps; DQN Table 3.1, 2 × 256, batch 512, one
gradient step per env step, 1 env) and ``small`` (the ``eos`` reproduction's quick/medium
config).

Command line::

    python -m spacemarl.bench_learners --preset direct-3-heterogeneous --updates 200
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import Any

import jax

import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.a2c import A2C, A2CConfig
from spacemarl.algos.dqn import DQN, DQNConfig
from spacemarl.bench import format_rate, machine_header, save_result
from spacemarl.envs.eos import make_eos
from spacemarl.experiments.eos import SMALL_A2C, SMALL_DQN

CONFIGS: dict[str, dict[str, dict[str, Any]]] = {
    "seed": {"a2c": {"num_envs": 16, "rollout_length": 5}, "dqn": {"num_envs": 1}},
    "small": {"a2c": dict(SMALL_A2C), "dqn": dict(SMALL_DQN)},
}


def bench_training(
    algo_name: str,
    preset: str = "direct-3-heterogeneous",
    config: dict[str, Any] | None = None,
    updates: int = 100,
    repeats: int = 3,
    seeds: int = 1,
) -> dict[str, Any]:
    """Team env-steps/s of one learner on one EOS preset (protocol in the module docstring).

    Args:
        algo_name: ``a2c`` or ``dqn``.
        preset: EOS preset.
        config: :class:`A2CConfig` / :class:`DQNConfig` fields (default: the seed's).
        updates: updates per timed call.
        repeats: timed calls (after one warm-up call that compiles).
        seeds: runs vmapped together.

    Returns:
        JSON-ready dict: ``algo``, ``preset``, ``config``, ``seeds``, ``updates``,
        ``env_steps_per_call``, ``seconds`` (per timed call), ``env_steps_per_s``,
        ``agent_steps_per_s``, ``updates_per_s``, ``compile_and_first_call_s``.
    """
    env, params = make_eos(preset)
    fields = dict(config or {})
    learner: A2C | DQN
    if algo_name == "a2c":
        learner = A2C(env, A2CConfig(**fields))
        steps = learner.config.rollout_length
    elif algo_name == "dqn":
        learner = DQN(env, DQNConfig(**{"total_updates": updates * (repeats + 1), **fields}))
        learner.check_memory(seeds)
        steps = learner.config.steps_per_update
    else:
        raise ValueError(f"bench_training: algo_name = {algo_name!r}; expected 'a2c' or 'dqn'")
    per_call = seeds * updates * learner.config.num_envs * steps
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    states = jax.jit(jax.vmap(learner.init, in_axes=(0, None)))(keys, params)

    def run_all(s: Any) -> Any:
        return jax.vmap(lambda one: learner._run(one, updates))(s)

    step = jax.jit(run_all)
    t0 = time.perf_counter()
    states, _ = jax.block_until_ready(step(states))
    first = time.perf_counter() - t0
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        states, _ = jax.block_until_ready(step(states))
        seconds.append(time.perf_counter() - t0)
    median = statistics.median(seconds)
    rate = per_call / median
    return {
        "algo": algo_name,
        "preset": preset,
        "config": fields,
        "seeds": seeds,
        "updates": updates,
        "env_steps_per_call": per_call,
        "seconds": seconds,
        "env_steps_per_s": rate,
        "agent_steps_per_s": rate * env.num_agents,
        "updates_per_s": seeds * updates / median,
        "compile_and_first_call_s": first,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Benchmark A2C and DQN (both configurations), print a table and save the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="direct-3-heterogeneous")
    parser.add_argument("--updates", type=int, default=100, help="updates per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--configs", default="seed,small", help="comma-separated: seed, small")
    parser.add_argument("--algos", default="a2c,dqn")
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args(argv)
    rows = []
    for config_name in args.configs.split(","):
        for algo_name in args.algos.split(","):
            row = bench_training(
                algo_name,
                args.preset,
                CONFIGS[config_name][algo_name],
                args.updates,
                args.repeats,
                args.seeds,
            )
            row["config_name"] = config_name
            rows.append(row)
            print(
                f"{algo_name:>4} {config_name:>5} {args.preset}: "
                f"{format_rate(row['env_steps_per_s'])} team env-steps/s, "
                f"{format_rate(row['agent_steps_per_s'])} agent-steps/s, "
                f"{row['updates_per_s']:.1f} updates/s"
            )
    result = {"benchmark": "learners", "machine": machine_header(), "results": rows}
    path = save_result(result, args.out, name=f"bench_learners_{args.preset}")
    print(f"saved {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
