"""Rover episodes/s and CCEA against the rover-domain lab code; CCEA generations/s, time split.

Two references for the lab code (Python/NumPy loops), neither re-run here, both constants:

- :data:`LAB_PUBLISHED`: the published figure of about 5 ms per 20-step episode of 3 rovers
  (SPEC), i.e. 200 episodes/s — not measured on this machine;
- :data:`LAB_MEASURED`: the lab code measured on this workplace's machine class
  (``BENCHMARKS.md``): about 37 episodes/s with 3 rovers, 2 POIs, 50-step episodes, CCEA with D,
  population 40. :func:`bench_lab_setting` runs our CCEA at that size; its ratio is the one to
  quote (the goal is ≥ 100×, ≥ 3,700 episodes/s).

``episodes``: full rover episodes (reset + ``max_steps`` steps) of random teams of the CCEA
policy network, one team per episode, vmapped over a batch and jitted; divided by
:data:`LAB_PUBLISHED` at its setting (3 rovers, 20 steps).

``ccea``: generations/s of CCEA runs (jitted ``algo.run`` of the learner protocol, vmapped over
seeds) and where a generation's time goes, by timing the same number of episodes in parts:

- ``env``: the generation's episodes with constant actions — the environment alone;
- ``rollouts``: the same episodes with random networks of the policy acting — environment +
  policy;
- ``generation``: the whole generation (rollouts, credit, selection, mutation).

``policy = rollouts − env`` and ``learner = generation − rollouts``, each as a fraction of the
generation (negative differences, which a busy machine can produce, are shown as 0). The
three are timed in rounds, one call of each per round. A generation's episodes
are counted, not assumed: the timed call is traced with the learner built on a
:class:`~spacemarl.bench.steps.StepCounter`, and the team env-steps in it, divided by the time
limit (an episode runner scans all ``max_steps`` steps), are its episodes (the population's
and the champion's evaluation episodes). Medians over repeats; each part is compiled before it
is timed.

Command line::

    spacemarl bench ccea --preset paper-fig4 --population 20
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from spacemarl.bench.common import (
    DEFAULT_RESULTS,
    format_machine,
    format_rate,
    load_average,
    machine_header,
    parse_positive_ints,
    positive_int,
    ratio,
    save_result,
    time_interleaved,
    time_jitted,
)
from spacemarl.bench.steps import count_steps

Array = jax.Array


@dataclass(frozen=True)
class LabReference:
    """A throughput of the rover-domain lab code, as a constant with its provenance.

    Attributes:
        episodes_per_s: episodes per second of the lab code.
        setting: the size it was measured at.
        source: where the number comes from (never this run).
    """

    episodes_per_s: float
    setting: str
    source: str


LAB_PUBLISHED = LabReference(
    200.0,
    "3 rovers, 20-step episodes",
    "published figure (SPEC: about 5 ms per 20-step 3-rover episode); a constant, not measured "
    "on this machine",
)
LAB_MEASURED = LabReference(
    37.0,
    "3 rovers, 2 POIs, 50-step episodes, CCEA with D, population 40",
    "the lab code measured on this machine class (BENCHMARKS.md, 2-core AMD EPYC, CPU); a "
    "constant, not re-run here",
)
# the lab code's measured setting, run by our CCEA (preset "random": POIs placed at random)
LAB_SETTING: dict[str, Any] = {
    "preset": "random",
    "overrides": {"n_rovers": 3, "n_pois": 2, "max_steps": 50},
    "reward": "difference",
    "population": 40,
    "seeds": 1,
}


def _make_ccea(
    preset: str, overrides: Mapping[str, Any] | None = None, config: Mapping[str, Any] | None = None
) -> tuple[Any, Any, Any]:
    """``(algo, env, params)``: the registered CCEA on ``rover-v0`` built through the registry."""
    import spacemarl.algos  # registers the learners
    import spacemarl.envs  # noqa: F401  (registers the environments)
    from spacemarl.algos.api import make_algorithm
    from spacemarl.core.registry import make

    env, params = make("rover-v0", preset, **dict(overrides or {}))
    return make_algorithm("ccea", env, dict(config or {})), env, params


def random_policy_params(template: Any, key: Array, batch: int) -> Any:
    """``batch`` draws of a policy: every leaf of ``template`` (shapes and dtypes, e.g. from
    ``algo.policy_template``) gains a leading ``(batch,)`` axis of standard-normal values."""
    leaves, treedef = jax.tree_util.tree_flatten(template)
    keys = jax.random.split(key, len(leaves))
    drawn = [
        jax.random.normal(k, (batch, *leaf.shape), leaf.dtype)
        for k, leaf in zip(keys, leaves, strict=True)
    ]
    return jax.tree_util.tree_unflatten(treedef, drawn)


def constant_act(env: Any, params: Any) -> Any:
    """An :data:`~spacemarl.algos.api.Act` of constant team actions: the middle of a bounded
    ``Box`` (zero where unbounded), action 0 of a ``Discrete`` space."""
    from spacemarl.core.spaces import Box

    spec = env.action_spec(params)
    shape = (env.num_agents, *spec.shape)
    if isinstance(spec, Box):
        low, high = jnp.asarray(spec.low, jnp.float32), jnp.asarray(spec.high, jnp.float32)
        middle = jnp.where(jnp.isfinite(low) & jnp.isfinite(high), (low + high) / 2, 0.0)
        actions = jnp.broadcast_to(middle, shape).astype(spec.dtype)
    else:
        actions = jnp.zeros(shape, spec.dtype)
    return lambda obs, key, mask, carry: (actions, carry)


def episodes_fn(
    algo: Any, env: Any, params: Any, count: int, act: bool = True
) -> Callable[[Array], Array]:
    """``key -> ()``: ``count`` episodes, vmapped, of random policy draws (``act``) or of
    constant actions; returns the sum of their final ``info.objective``."""
    from spacemarl.algos.common.rollout import observation_actor, play_episode

    template = algo.policy_template(params)
    still = constant_act(env, params)

    def run(key: Array) -> Array:
        k_team, k_ep = jax.random.split(key)
        teams = random_policy_params(template, k_team, count)

        def one(team: Any, k: Array) -> Array:
            policy = algo.make_policy(team, deterministic=True) if act else still
            result = play_episode(env, params, observation_actor(policy), k, algo.init_carry())
            return result.info.objective

        return jnp.sum(jax.vmap(one)(teams, jax.random.split(k_ep, count)))

    return run


def bench_episodes(
    batches: Sequence[int] = (1, 1024, 8192),
    n_rovers: int = 3,
    max_steps: int = 20,
    repeats: int = 5,
    preset: str = "random",
) -> dict[str, Any]:
    """Rover episodes/s of random policy-network teams at each batch size, with the ratio to
    :data:`LAB_PUBLISHED` (a constant from a published figure, at 3 rovers and 20 steps).

    Returns:
        ``rows``: one dict per batch (``batch``, ``episodes_per_s``,
        ``ratio_to_lab_published``, ``seconds``), ``setting``, ``lab_published`` (the
        constant and its source) and the machine header.
    """
    algo, env, params = _make_ccea(
        preset, {"n_rovers": n_rovers, "max_steps": max_steps}, {"population_size": 2}
    )
    rows = []
    for batch in batches:
        timing = time_jitted(episodes_fn(algo, env, params, batch), jax.random.PRNGKey, repeats)
        rate = batch / timing.median_s
        rows.append(
            {
                "batch": batch,
                "episodes_per_s": rate,
                "ratio_to_lab_published": ratio(rate, LAB_PUBLISHED.episodes_per_s),
                "seconds": timing.median_s,
                "compile_s": timing.compile_s,
            }
        )
    return {
        "kind": "spacemarl.bench_episodes",
        "setting": {"preset": preset, "n_rovers": n_rovers, "max_steps": max_steps},
        "lab_published": vars(LAB_PUBLISHED),
        "rows": rows,
        "machine": machine_header(),
    }


def bench_ccea(
    preset: str = "paper-fig4",
    population: int = 20,
    seeds: int = 1,
    generations: int = 10,
    repeats: int = 3,
    eval_episodes: int | None = 4,
    reward: str = "difference",
    overrides: Mapping[str, Any] | None = None,
    time_split: bool = True,
) -> dict[str, Any]:
    """CCEA generations/s and episodes/s at one size, and the env / policy / learner split.

    ``seeds`` CCEA runs are vmapped as in the reproductions (``jit(vmap(algo.run))`` of the
    learner protocol); every timing covers ``generations`` generations (one jitted scan), each
    timed call from freshly initialised populations.

    Args:
        preset: rover preset; reward: its reward structure; overrides: other rover settings.
        population: CCEA ``population_size``; eval_episodes: its ``eval_episodes``
            (``None``: the learner's default).
        seeds: CCEA runs vmapped.
        generations: generations per timed call.
        repeats: timed calls (median).
        time_split: also time the episodes alone (``env``, ``rollouts``) for the split.

    Returns:
        ``setting``, ``env_steps_per_generation`` and ``episodes_per_generation`` (one seed,
        counted), ``generations_per_s`` and ``episodes_per_s`` (all seeds),
        ``seconds`` (medians), ``compile_s``, ``time_split`` (fractions, or ``None``) and the
        machine header.
    """
    config: dict[str, Any] = {"population_size": population}
    if eval_episodes is not None:
        config["eval_episodes"] = eval_episodes
    algo, env, params = _make_ccea(preset, {**dict(overrides or {}), "reward": reward}, config)

    def state_for(r: int) -> Any:
        keys = jax.random.split(jax.random.PRNGKey(r), seeds)
        return jax.vmap(algo.init, in_axes=(0, None))(keys, params)

    def run(states: Any) -> Any:
        return jax.vmap(lambda s: algo.run(s, generations))(states)

    def counted_call(counter: Any) -> Any:
        from spacemarl.algos.api import make_algorithm

        on_counter = make_algorithm("ccea", counter, config)
        return jax.vmap(lambda s: on_counter.run(s, generations))

    steps = count_steps(env, counted_call, state_for(0))
    steps_per_generation = steps / (generations * seeds)
    episodes_per_generation = steps_per_generation / env.max_steps
    total_episodes = episodes_per_generation * generations * seeds

    parts: dict[str, tuple[Callable[[Any], Any], Callable[[int], Any]]] = {
        "generations": (run, state_for)
    }
    if time_split:
        per_call = round(episodes_per_generation * seeds)

        def rollouts(act: bool) -> Callable[[Array], Array]:
            play = episodes_fn(algo, env, params, per_call, act)

            def scan(key: Array) -> Array:
                def body(total: Array, k: Array) -> tuple[Array, None]:
                    return total + play(k), None

                keys = jax.random.split(key, generations)
                return jax.lax.scan(body, jnp.float32(0), keys)[0]

            return scan

        parts |= {
            "rollouts": (rollouts(True), jax.random.PRNGKey),
            "env": (rollouts(False), jax.random.PRNGKey),
        }
    timings = time_interleaved(parts, repeats)
    seconds = {name: timing.median_s for name, timing in timings.items()}
    generation_s = seconds["generations"]
    split = None
    if time_split:
        rollout_s, env_s = seconds["rollouts"], seconds["env"]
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
            "overrides": dict(overrides or {}),
            "n_rovers": env.num_agents,
            "max_steps": env.max_steps,
            "population": population,
            "seeds": seeds,
            "eval_episodes": algo.config.eval_episodes,
            "generations_timed": generations,
        },
        "env_steps_per_generation": steps_per_generation,
        "episodes_per_generation": episodes_per_generation,
        "generations_per_s": generations * seeds / generation_s,
        "episodes_per_s": total_episodes / generation_s,
        "seconds": seconds,
        "compile_s": timings["generations"].compile_s,
        "time_split": split,
        "machine": machine_header(),
    }


def bench_lab_setting(generations: int = 10, repeats: int = 3) -> dict[str, Any]:
    """Our CCEA at the lab code's measured setting (:data:`LAB_SETTING`: 3 rovers, 2 POIs,
    50-step episodes, D, population 40, one run) and its ratio to :data:`LAB_MEASURED`.

    Returns:
        :func:`bench_ccea`'s dict (no time split) with ``lab_measured`` (the constant and its
        source) and ``ratio_to_lab_measured`` (our episodes/s over the lab code's).
    """
    s = LAB_SETTING
    result = bench_ccea(
        preset=s["preset"],
        population=s["population"],
        seeds=s["seeds"],
        generations=generations,
        repeats=repeats,
        eval_episodes=None,
        reward=s["reward"],
        overrides=s["overrides"],
        time_split=False,
    )
    result["kind"] = "spacemarl.bench_ccea_lab_setting"
    result["lab_measured"] = vars(LAB_MEASURED)
    result["ratio_to_lab_measured"] = ratio(result["episodes_per_s"], LAB_MEASURED.episodes_per_s)
    return result


def format_report(
    episodes: Mapping[str, Any], lab: Mapping[str, Any], ccea: Mapping[str, Any]
) -> str:
    """A plain-text report of the three benchmarks; the ratio to quote comes first."""
    s = episodes["setting"]
    lab_s = lab["setting"]
    lines = [
        f"machine: {format_machine(lab.get('machine', {}))}",
        "",
        f"CCEA at the lab code's measured setting ({LAB_MEASURED.setting}; "
        f"{lab['episodes_per_generation']:g} episodes per generation, "
        f"{lab_s['seeds']} run): {format_rate(lab['episodes_per_s'])} episodes/s = "
        f"{lab['ratio_to_lab_measured']:.0f}× the lab code's "
        f"{LAB_MEASURED.episodes_per_s:g} episodes/s  <- the ratio to quote",
        f"  lab code: {LAB_MEASURED.source}",
        "",
        f"rover episodes ({s['n_rovers']} rovers, {s['max_steps']} steps, random policy "
        f"networks, vmapped) against the lab code's published "
        f"{LAB_PUBLISHED.episodes_per_s:g} episodes/s",
        f"  lab code: {LAB_PUBLISHED.source}",
        f"{'batch':>8} {'episodes/s':>12} {'× published':>12}",
    ]
    for row in episodes["rows"]:
        lines.append(
            f"{row['batch']:>8} {format_rate(row['episodes_per_s']):>12} "
            f"{row['ratio_to_lab_published']:>12.0f}"
        )
    c, split = ccea["setting"], ccea["time_split"]
    lines += [
        "",
        f"CCEA on {c['preset']} ({c['n_rovers']} rovers, T = {c['max_steps']}, population "
        f"{c['population']}, {ccea['episodes_per_generation']:g} episodes per generation, "
        f"{c['seeds']} seed(s) vmapped, reward {c['reward']}):",
        f"  {ccea['generations_per_s']:.2f} generations/s, "
        f"{format_rate(ccea['episodes_per_s'])} episodes/s inside the learner",
    ]
    if split is not None:
        lines.append(
            f"  time split: env {100 * split['env']:.0f} %, policy {100 * split['policy']:.0f} %, "
            f"learner (credit is in env; selection, mutation, bookkeeping) "
            f"{100 * split['learner']:.0f} %"
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``spacemarl bench ccea``."""
    parser.add_argument("--preset", default="paper-fig4", help="rover preset of the CCEA run")
    parser.add_argument("--population", type=positive_int, default=20, help="networks per rover")
    parser.add_argument("--seeds", type=positive_int, default=8, help="CCEA runs vmapped")
    parser.add_argument(
        "--generations", type=positive_int, default=10, help="generations per timing"
    )
    parser.add_argument("--repeats", type=positive_int, default=3, help="timed repeats (median)")
    parser.add_argument(
        "--batches",
        type=parse_positive_ints,
        default=(1, 1024, 8192),
        help="episode batch sizes (default 1,1024,8192)",
    )
    parser.add_argument("--results", default=DEFAULT_RESULTS, help="JSON output folder")
    parser.add_argument("--no-save", action="store_true", help="do not write the JSON result")


def run_from_args(args: argparse.Namespace) -> int:
    """Run the three benchmarks with parsed options, print the report, save the JSON."""
    lab = bench_lab_setting(args.generations, args.repeats)
    episodes = bench_episodes(args.batches, repeats=max(args.repeats, 3))
    ccea = bench_ccea(args.preset, args.population, args.seeds, args.generations, args.repeats)
    after = load_average()
    print(format_report(episodes, lab, ccea))
    print(f"load average after: {'/'.join(str(x) for x in after)}")
    result: dict[str, Any] = {
        "kind": "spacemarl.bench_ccea_all",
        "lab_setting": lab,
        "episodes": episodes,
        "ccea": ccea,
        "load_average_after": after,
    }
    if not args.no_save:
        print(f"saved: {save_result(result, args.results, name='bench_ccea')}")
    return 0
