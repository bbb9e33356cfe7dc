"""Training throughput of every registered learner, through the learner protocol.

``spacemarl bench learners`` knows no learner by name: it asks the registry
(:func:`~spacemarl.algos.api.registered_algorithms`) for every learner, builds each with
``make_algorithm(name, env, config)`` and times what every caller of the protocol runs — the
jitted ``algo.run(state, updates)``, vmapped over seeds.

Protocol, per learner:

1. The environment: the first of ``settings`` (default :data:`DEFAULT_SETTINGS`: ``rover-v0``
   ``paper-fig4``, then ``eos-v0`` ``direct-3-heterogeneous``, then ``corridor-v0`` ``team``)
   that the learner accepts — its :class:`~spacemarl.algos.api.Requirements` refuse the others
   (discrete-action learners fall through to EOS; evolution, which reads
   ``info.objective``, runs on the rover) — or the one named on the command line.
2. The config: the learner's documented defaults, with the fields given as overrides.
3. ``seeds`` states from ``vmap(algo.init)``; then ``jit(vmap(lambda s: algo.run(s, updates)))``
   is compiled ahead of time (``compile_s``), called once (``first_call_s``), and called
   ``repeats`` more times, each from the state the previous call left (training goes on),
   each ending in ``block_until_ready``. Rates use the median of the timed calls.
4. The work of one call, counted rather than assumed: the same call, traced (not run) with the
   learner built on :class:`~spacemarl.bench.steps.StepCounter`, and every team env-step in
   it counted (rollout steps, replay-filling steps, every episode of a population and the
   champion's evaluation episodes alike; an episode runner scans the whole time limit, so its
   steps are ``max_steps`` per episode).

Reported: ``env_steps_per_s`` (team env-steps, all seeds together, per second of a call),
``agent_steps_per_s`` (× team size), ``updates_per_s`` (updates of all seeds per second; an
update is a rollout and its gradient steps, or a generation), ``compile_s`` and
``first_call_s`` apart. With JAX's persistent compilation cache on, ``compile_s`` may be a
cache read (the machine header names the cache folder).

Memory (``memory``): XLA's buffer sizes of the compiled call (``memory_analysis``: arguments
— the training states — outputs, temporaries; ``peak_mb`` = argument + output + temp − alias,
what one call holds at once on the device), the process's peak resident set after the learner
(``peak_rss_mb``: the maximum since the process started, so over every learner benchmarked
before it too) and, where the device reports it (GPU), its ``peak_bytes_in_use``.

Profile (``profile``, learners with ``num_envs`` and ``rollout_length`` config fields: the
on-policy ones), timed in the same rounds as the training call (``time_interleaved``), each part
``updates × rollout_length`` vectorised steps of ``num_envs`` environments per seed, vmapped
over the seeds like the training call:

- ``env``: the environments alone — uniform random allowed actions (one masked categorical or
  uniform draw per step for all environments), ``step_envs`` in a scan;
- ``collect_random``: the shared :class:`~spacemarl.algos.common.collector.Collector` with those
  random actions (adds the episode tracker, the transition record, the key splits);
- ``collect``: the Collector with the learner's stochastic acting policy (``make_policy(…,
  deterministic=False)`` of the initial parameters, through ``act_sampler``).

Shares of the training call's median: ``env``; ``bookkeeping`` = collect_random − env;
``acting`` = collect − collect_random (policy forward passes and sampling); ``learning`` = the
training call − collect (returns / advantages, losses, gradient steps, optimiser, metrics — and
whatever a learner records while collecting beyond the acting policy, e.g. PPO's values and
log-probabilities). Differences of medians of a loaded machine can come out slightly negative.

Command line::

    spacemarl bench learners                          # every registered learner, quick size
    spacemarl bench learners --algos a2c --config a2c.num_envs=64 --seeds 4
    spacemarl bench learners --algos a2c,dqn --env eos-v0 --preset single
    spacemarl bench learners --algos ippo,mappo,mapoca --on eos-v0:direct-3-heterogeneous \
        --on corridor-v0:team --every                 # each learner on both settings
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax

from spacemarl.bench.common import (
    DEFAULT_RESULTS,
    Timing,
    format_machine,
    format_rate,
    load_average,
    machine_header,
    parse_setting,
    peak_rss_mb,
    positive_int,
    save_result,
    time_interleaved,
    to_jsonable,
)
from spacemarl.bench.steps import count_steps

RESULT_KIND = "spacemarl.bench_learners"


@dataclass(frozen=True)
class BenchSetting:
    """An environment a learner may be benchmarked on.

    Attributes:
        env_id: registered environment id.
        preset: its preset (``None``: the environment's default).
        overrides: constructor settings / parameter fields for ``make``.
    """

    env_id: str
    preset: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)


# tried in this order; each learner takes the first whose requirements it meets
DEFAULT_SETTINGS: tuple[BenchSetting, ...] = (
    BenchSetting("rover-v0", "paper-fig4"),
    BenchSetting("eos-v0", "direct-3-heterogeneous"),
    BenchSetting("corridor-v0", "team"),
)


def throughput(
    env_steps_per_call: int, updates_per_call: int, seeds: int, seconds: float, num_agents: int
) -> dict[str, float]:
    """Rates of one timed call.

    Args:
        env_steps_per_call: team env-steps of all seeds in one call.
        updates_per_call: updates per seed in one call.
        seeds: seeds vmapped.
        seconds: wall-clock seconds of the call.
        num_agents: team size.

    Returns:
        ``env_steps_per_s = env_steps_per_call / seconds``, ``agent_steps_per_s`` (× team
        size) and ``updates_per_s = seeds · updates_per_call / seconds``.
    """
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"throughput: seconds = {seconds!r} must be a positive number")
    rate = env_steps_per_call / seconds
    return {
        "env_steps_per_s": rate,
        "agent_steps_per_s": rate * num_agents,
        "updates_per_s": seeds * updates_per_call / seconds,
    }


def accepted_settings(
    name: str,
    config: Mapping[str, Any] | None,
    settings: Sequence[BenchSetting] = DEFAULT_SETTINGS,
) -> tuple[list[tuple[BenchSetting, Any, Any, Any]], list[str]]:
    """Every one of ``settings`` that learner ``name`` accepts, with the learner built on it.

    Returns:
        ``([(setting, algo, env, params), …], refusals)``: the accepted settings in order and
        one line per refused one (its ``ValueError``).
    """
    import spacemarl.algos  # registers the learners
    import spacemarl.envs  # noqa: F401  (registers the environments)
    from spacemarl.algos.api import make_algorithm
    from spacemarl.core.registry import make

    accepted, refusals = [], []
    for setting in settings:
        env, params = make(setting.env_id, setting.preset, **dict(setting.overrides))
        try:
            algo = make_algorithm(name, env, dict(config or {}))
        except ValueError as err:
            refusals.append(f"{setting.env_id} ({setting.preset or 'default'}): {err}")
            continue
        accepted.append((setting, algo, env, params))
    return accepted, refusals


def choose_setting(
    name: str,
    config: Mapping[str, Any] | None,
    settings: Sequence[BenchSetting] = DEFAULT_SETTINGS,
) -> tuple[BenchSetting, Any, Any, Any]:
    """The first of ``settings`` that learner ``name`` accepts, with the learner built on it.

    Returns:
        ``(setting, algo, env, params)``.

    Raises:
        ValueError: no setting fits; the message gives every setting's refusal.
    """
    accepted, refusals = accepted_settings(name, config, settings)
    if not accepted:
        raise ValueError(f"bench learners: no setting fits {name!r}: " + "; ".join(refusals))
    return accepted[0]


PROFILE_PARTS = ("env", "bookkeeping", "acting", "learning")


def profile_functions(algo: Any, updates: int) -> dict[str, Any] | None:
    """The profile's timed parts of an on-policy learner (module docstring), or None.

    Each part maps ``(loop, policy_params, env_params)`` — a batch over seeds is made by
    ``vmap`` — to ``((loop, policy_params, env_params), checksum)``, so calls chain like the
    training call's; the checksum (a sum over the recorded transitions) keeps XLA from
    dropping the record.

    Args:
        algo: a built learner; profiled if its config has ``num_envs`` and ``rollout_length``.
        updates: updates per call (the parts step ``updates × rollout_length`` times).

    Returns:
        ``{"start": start(key, env_params) -> EnvLoop, "env": …, "collect_random": …,
        "collect": …}`` or None for a learner without those config fields.
    """
    import jax.numpy as jnp

    from spacemarl.algos.common.collector import Collector, act_sampler
    from spacemarl.algos.common.distributions import MaskedCategorical
    from spacemarl.algos.common.vec_env import step_envs
    from spacemarl.core.spaces import Discrete

    cfg = algo.config
    if not (hasattr(cfg, "num_envs") and hasattr(cfg, "rollout_length")):
        return None
    env = algo.env
    spec_params = env.default_params()  # the action spec is static; only its shape is read
    collector = Collector(env, int(cfg.num_envs), record_global_state=algo.requires.global_state)
    length = int(cfg.rollout_length)

    space = env.action_spec(spec_params)

    def random_actions(ts: Any, key: Any) -> Any:
        # one draw for the whole batch, as the learners' samplers do, so that the acting
        # share is the policy's cost and not a difference of sampling schemes
        if isinstance(space, Discrete):
            logits = jnp.zeros(ts.action_mask.shape, jnp.float32)
            return MaskedCategorical.create(logits, ts.action_mask).sample(key)
        shape = (*ts.reward.shape, *space.shape)
        low = jnp.broadcast_to(jnp.asarray(space.low, jnp.float32), shape)
        high = jnp.broadcast_to(jnp.asarray(space.high, jnp.float32), shape)
        return jax.random.uniform(key, shape, jnp.float32, low, high)

    def random_sampler(ts: Any, key: Any, carry: Any) -> Any:
        return random_actions(ts, key), (), carry

    def checksum(rollout: Any) -> Any:
        return sum(jnp.sum(leaf.astype(jnp.float32)) for leaf in jax.tree_util.tree_leaves(rollout))

    def collect_with(policy: bool) -> Any:
        def part(arg: Any) -> Any:
            loop, policy_params, env_params = arg
            sample = (
                act_sampler(algo.make_policy(policy_params, deterministic=False))
                if policy
                else random_sampler
            )

            def body(lp: Any, _: None) -> Any:
                lp, rollout = collector.collect(lp, sample, env_params, length)
                return lp, checksum(rollout)

            loop, sums = jax.lax.scan(body, loop, None, length=updates)
            return (loop, policy_params, env_params), jnp.sum(sums)

        return part

    def env_only(arg: Any) -> Any:
        loop, policy_params, env_params = arg

        def body(carry: Any, _: None) -> Any:
            env_state, ts, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            env_state, ts = step_envs(env, k_env, env_state, random_actions(ts, k_act), env_params)
            return (env_state, ts, key), jnp.sum(ts.reward)

        (env_state, ts, key), rewards = jax.lax.scan(
            body, (loop.env_state, loop.timestep, loop.key), None, length=updates * length
        )
        loop = dataclasses.replace(loop, env_state=env_state, timestep=ts, key=key)
        return (loop, policy_params, env_params), jnp.sum(rewards)

    def start(key: Any, env_params: Any) -> Any:
        k_reset, k_loop = jax.random.split(key)
        return collector.start(k_reset, k_loop, env_params, algo.init_carry())

    return {
        "start": start,
        "env": env_only,
        "collect_random": collect_with(False),
        "collect": collect_with(True),
    }


def profile_shares(timings: Mapping[str, Timing]) -> dict[str, float]:
    """Shares of the training call's median (``"run"``) by part (module docstring)."""
    run = timings["run"].median_s
    env = timings["env"].median_s
    random = timings["collect_random"].median_s
    collect = timings["collect"].median_s
    seconds = {
        "env": env,
        "bookkeeping": random - env,
        "acting": collect - random,
        "learning": run - collect,
    }
    return {part: seconds[part] / run for part in PROFILE_PARTS}


def _memory_row(timing: Timing) -> dict[str, Any]:
    mb = 2.0**20
    row: dict[str, Any] = {"peak_rss_mb": peak_rss_mb()}
    if timing.memory is not None:
        row.update({f"{k}_mb": v / mb for k, v in timing.memory.items()})
    stats = jax.devices()[0].memory_stats()
    if stats and "peak_bytes_in_use" in stats:
        row["device_peak_mb"] = stats["peak_bytes_in_use"] / mb
    return row


def bench_learner(
    name: str,
    config: Mapping[str, Any] | None = None,
    settings: Sequence[BenchSetting] = DEFAULT_SETTINGS,
    seeds: int = 1,
    updates: int = 20,
    repeats: int = 3,
    seed: int = 0,
    profile: bool = True,
) -> dict[str, Any]:
    """Training throughput of one registered learner on the first of ``settings`` it accepts
    (protocol in the module docstring); :func:`bench_built` has the details."""
    setting, algo, env, params = choose_setting(name, config, settings)
    return bench_built(
        name, config, setting, algo, env, params, seeds, updates, repeats, seed, profile
    )


def bench_built(
    name: str,
    config: Mapping[str, Any] | None,
    setting: BenchSetting,
    algo: Any,
    env: Any,
    params: Any,
    seeds: int = 1,
    updates: int = 20,
    repeats: int = 3,
    seed: int = 0,
    profile: bool = True,
) -> dict[str, Any]:
    """Training throughput, memory and profile of learner ``algo`` built on ``setting``.

    Args:
        name: the registered learner's name; config: its config overrides.
        setting, algo, env, params: from :func:`accepted_settings`.
        seeds: runs vmapped together.
        updates: updates per call of ``algo.run`` (static: one compile).
        repeats: timed calls after the first.
        seed: base PRNG seed of the runs.
        profile: also time the profile's parts (on-policy learners).

    Returns:
        A JSON-ready dict: ``algo``, ``summary``, ``env_id``, ``preset``, ``overrides``,
        ``num_agents``, ``config`` (every field), ``config_overrides``, ``seeds``,
        ``updates_per_call``, ``env_steps_per_call`` (all seeds), ``env_steps_per_update``
        (one seed), ``compile_s``, ``first_call_s``, ``seconds`` (each timed call),
        ``median_s``, the rates of :func:`throughput` at the median, ``memory`` and
        ``profile`` (``None`` where not profiled; else ``median_s`` per part and ``shares``).
    """
    from spacemarl.algos.api import algorithm_spec, config_to_dict, make_algorithm

    for label, value in (("seeds", seeds), ("updates", updates), ("repeats", repeats)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"bench learners: {label} = {value!r} must be an integer ≥ 1")
    keys = jax.random.split(jax.random.PRNGKey(seed), seeds)
    init = jax.jit(jax.vmap(algo.init, in_axes=(0, None)))
    states = jax.block_until_ready(init(keys, params))
    parts: dict[str, Any] = {
        "run": (jax.vmap(lambda s: algo.run(s, updates)), lambda _: states),
    }
    functions = profile_functions(algo, updates) if profile else None
    if functions is not None:
        start = jax.jit(jax.vmap(functions["start"], in_axes=(0, None)))
        loops = start(jax.random.split(jax.random.PRNGKey(seed + 1), seeds), params)
        batched_params = jax.tree_util.tree_map(
            lambda x: jax.numpy.broadcast_to(x, (seeds, *jax.numpy.shape(x))), params
        )
        arg = jax.block_until_ready((loops, jax.vmap(algo.policy_params)(states), batched_params))
        for part in ("env", "collect_random", "collect"):
            parts[part] = (jax.vmap(functions[part]), lambda _, a=arg: a)
    timings = time_interleaved(parts, repeats, chain=True)
    timing = timings["run"]

    def counted_call(counter: Any) -> Any:
        learner = make_algorithm(name, counter, dict(config or {}))
        return jax.vmap(lambda s: learner.run(s, updates))

    env_steps = count_steps(env, counted_call, states)
    if env_steps <= 0:
        raise ValueError(f"bench learners: {name} took no environment step in {updates} updates")
    median = timing.median_s
    profiled = None
    if functions is not None:
        profiled = {
            "median_s": {part: timings[part].median_s for part in parts},
            "shares": profile_shares(timings),
        }
    return {
        "algo": name,
        "summary": algorithm_spec(name).summary,
        "env_id": setting.env_id,
        "preset": setting.preset,
        "overrides": to_jsonable(dict(setting.overrides)),
        "num_agents": env.num_agents,
        "config": config_to_dict(algo.config),
        "config_overrides": to_jsonable(dict(config or {})),
        "seeds": seeds,
        "updates_per_call": updates,
        "env_steps_per_call": env_steps,
        "env_steps_per_update": env_steps / (seeds * updates),
        "compile_s": timing.compile_s,
        "first_call_s": timing.first_call_s,
        "seconds": list(timing.seconds),
        "median_s": median,
        **throughput(env_steps, updates, seeds, median, env.num_agents),
        "memory": _memory_row(timing),
        "profile": profiled,
    }


def bench_learners(
    names: Sequence[str] | None = None,
    configs: Mapping[str, Mapping[str, Any]] | None = None,
    settings: Sequence[BenchSetting] = DEFAULT_SETTINGS,
    seeds: int = 1,
    updates: int = 20,
    repeats: int = 3,
    seed: int = 0,
    every: bool = False,
    profile: bool = True,
) -> dict[str, Any]:
    """:func:`bench_learner` for each of ``names`` (default: every registered learner).

    A learner that fails (no setting fits, an error while running) gives a row
    ``{"algo": name, "error": "…"}`` and the others still run.

    Args:
        names: learners to benchmark (``None``: :func:`registered_algorithms`).
        configs: per-learner config overrides, ``{name: {field: value}}``.
        settings, seeds, updates, repeats, seed, profile: as for :func:`bench_built`.
        every: one row per setting the learner accepts (default: the first it accepts).

    Returns:
        ``kind``, ``protocol``, ``settings`` (the environments tried), ``seeds``,
        ``updates_per_call``, ``repeats``, ``machine`` (:func:`machine_header`, taken before
        the runs), ``load_average_after`` and ``results``: one row per learner.
    """
    import spacemarl.algos  # noqa: F401  (registers the learners)
    from spacemarl.algos.api import algorithm_spec, registered_algorithms

    chosen = list(registered_algorithms() if names is None else names)
    configs = dict(configs or {})
    for name in [*chosen, *configs]:
        algorithm_spec(name)  # unknown names fail before anything runs
    unused = sorted(set(configs) - set(chosen))
    if unused:
        raise ValueError(f"bench learners: config given for {unused}, which are not benchmarked")
    machine = machine_header()
    results: list[dict[str, Any]] = []
    for name in chosen:
        config = configs.get(name)
        try:
            accepted, refusals = accepted_settings(name, config, settings)
            if not accepted:
                raise ValueError(
                    f"bench learners: no setting fits {name!r}: " + "; ".join(refusals)
                )
        except Exception as err:  # one learner's failure is reported, not fatal
            results.append({"algo": name, "error": f"{type(err).__name__}: {err}"})
            continue
        for setting, algo, env, params in accepted if every else accepted[:1]:
            try:
                results.append(
                    bench_built(
                        name,
                        config,
                        setting,
                        algo,
                        env,
                        params,
                        seeds,
                        updates,
                        repeats,
                        seed,
                        profile,
                    )
                )
            except Exception as err:
                results.append(
                    {
                        "algo": name,
                        "env_id": setting.env_id,
                        "preset": setting.preset,
                        "error": f"{type(err).__name__}: {err}",
                    }
                )
    return {
        "kind": RESULT_KIND,
        "protocol": (
            "jit(vmap over seeds of algo.run(state, updates)) compiled ahead of time; one first "
            "call, then median of the timed calls, each continuing from the last state; "
            "env-steps counted in the traced call (StepCounter)"
        ),
        "settings": [to_jsonable(vars(s) | {"overrides": dict(s.overrides)}) for s in settings],
        "every_setting": every,
        "seeds": seeds,
        "updates_per_call": updates,
        "repeats": repeats,
        "machine": machine,
        "load_average_after": load_average(),
        "results": results,
    }


def _profile_text(profile: Mapping[str, Any] | None) -> str:
    if not profile:
        return "—"
    shares = profile["shares"]
    return " / ".join(f"{100 * shares[part]:.0f}" for part in PROFILE_PARTS)


def _peak_text(memory: Mapping[str, Any] | None) -> str:
    if not memory or "peak_mb" not in memory:
        return "—"
    return f"{memory['peak_mb']:.2f}"


def format_table(result: Mapping[str, Any]) -> str:
    """A markdown table of :func:`bench_learners`'s result under the machine line."""
    lines = [
        f"spacemarl bench learners: {result['seeds']} seed(s) vmapped, "
        f"{result['updates_per_call']} updates per call, median of {result['repeats']} calls",
        f"machine: {format_machine(result.get('machine', {}))}; load average after: "
        f"{'/'.join(str(x) for x in result.get('load_average_after', []))}",
        "",
        "| learner | env (preset) | agents | env-steps / update | team env-steps/s "
        "| agent-steps/s | updates/s | compile s | first call s | peak MB (XLA) "
        "| % env / bookkeeping / acting / learning |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for row in result["results"]:
        if "error" in row:
            where = f"{row['env_id']} ({row['preset'] or 'default'}) " if "env_id" in row else ""
            lines.append(
                f"| {row['algo']} | {where}failed: {row['error'][:100]} | | | | | | | | | |"
            )
            continue
        lines.append(
            f"| {row['algo']} | {row['env_id']} ({row['preset'] or 'default'}) | "
            f"{row['num_agents']} | {row['env_steps_per_update']:g} | "
            f"{format_rate(row['env_steps_per_s'])} | {format_rate(row['agent_steps_per_s'])} | "
            f"{format_rate(row['updates_per_s'])} | {row['compile_s']:.1f} | "
            f"{row['first_call_s']:.2f} | {_peak_text(row.get('memory'))} | "
            f"{_profile_text(row.get('profile'))} |"
        )
    return "\n".join(lines)


def parse_on(text: str) -> BenchSetting:
    """``"ENV[:PRESET]"`` → a :class:`BenchSetting` (``--on``)."""
    env_id, _, preset = text.partition(":")
    if not env_id:
        raise argparse.ArgumentTypeError(
            f"--on expects ENV[:PRESET], e.g. eos-v0:single; got {text!r}"
        )
    return BenchSetting(env_id, preset or None)


def parse_config_setting(text: str) -> tuple[str, str, Any]:
    """``"ALGO.FIELD=VALUE"`` → ``(ALGO, FIELD, VALUE)`` (VALUE read as JSON, else a string)."""
    name, value = parse_setting(text)
    algo, dot, field_name = name.partition(".")
    if not dot or not algo or not field_name:
        raise argparse.ArgumentTypeError(
            f"--config expects ALGO.FIELD=VALUE, e.g. a2c.num_envs=64; got {text!r}"
        )
    return algo, field_name, value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``spacemarl bench learners``."""
    parser.add_argument(
        "--algos",
        default=None,
        help="comma-separated learners (default: every registered learner)",
    )
    parser.add_argument(
        "--env",
        default=None,
        help="benchmark every learner on this environment id (default: the first of "
        + ", ".join(f"{s.env_id} {s.preset}" for s in DEFAULT_SETTINGS)
        + " that the learner accepts)",
    )
    parser.add_argument("--preset", default=None, help="preset of --env (default: its default)")
    parser.add_argument(
        "--on",
        dest="on",
        action="append",
        type=parse_on,
        default=[],
        metavar="ENV[:PRESET]",
        help="a setting to try, repeatable, in order (instead of --env and the defaults)",
    )
    parser.add_argument(
        "--every",
        action="store_true",
        help="benchmark each learner on every setting it accepts (default: the first)",
    )
    parser.add_argument(
        "--no-profile",
        action="store_true",
        help="skip the profile (env / bookkeeping / acting / learning) of on-policy learners",
    )
    parser.add_argument(
        "--set",
        dest="settings",
        action="append",
        type=parse_setting,
        default=[],
        metavar="NAME=VALUE",
        help="environment override of --env (VALUE parsed as JSON); repeatable",
    )
    parser.add_argument(
        "--config",
        dest="configs",
        action="append",
        type=parse_config_setting,
        default=[],
        metavar="ALGO.FIELD=VALUE",
        help="a learner's config field (VALUE parsed as JSON); repeatable",
    )
    parser.add_argument("--seeds", type=positive_int, default=1, help="seeds vmapped (default 1)")
    parser.add_argument(
        "--updates", type=positive_int, default=20, help="updates per timed call (default 20)"
    )
    parser.add_argument(
        "--repeats", type=positive_int, default=3, help="timed calls, median (default 3)"
    )
    parser.add_argument("--seed", type=int, default=0, help="base PRNG seed (default 0)")
    parser.add_argument("--results", default=DEFAULT_RESULTS, help="JSON output folder")
    parser.add_argument("--no-save", action="store_true", help="do not write the JSON result")


def run_from_args(args: argparse.Namespace) -> int:
    """Run :func:`bench_learners` with parsed options; print the table, save the JSON.

    Returns 1 if some learner failed (its row says why), else 0.
    """
    if args.env is None and (args.preset is not None or args.settings):
        raise ValueError("bench learners: --preset and --set need --env")
    if args.on and args.env is not None:
        raise ValueError("bench learners: give --env or --on, not both")
    settings: tuple[BenchSetting, ...] = (
        tuple(args.on)
        if args.on
        else DEFAULT_SETTINGS
        if args.env is None
        else (BenchSetting(args.env, args.preset, dict(args.settings)),)
    )
    configs: dict[str, dict[str, Any]] = {}
    for algo, field_name, value in args.configs:
        configs.setdefault(algo, {})[field_name] = value
    names = None if args.algos is None else [n.strip() for n in args.algos.split(",") if n.strip()]
    result = bench_learners(
        names,
        configs,
        settings,
        args.seeds,
        args.updates,
        args.repeats,
        args.seed,
        every=args.every,
        profile=not args.no_profile,
    )
    print(format_table(result))
    if not args.no_save:
        print(f"saved: {save_result(result, args.results, name='bench_learners')}")
    return 1 if any("error" in row for row in result["results"]) else 0
