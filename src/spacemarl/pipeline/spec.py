"""``RunSpec``: everything one training run needs, as a frozen, validated, JSON-ready value.

A run is one environment setting (registered id, preset, overrides) × one learner (registered
name, its config fields) × ``seeds`` seeds trained together (vmapped), for ``updates``
updates in chunks of ``chunk``, plus how its curves are logged and how it is evaluated. The
spec travels as JSON (to runner workers, beside checkpoints and saved policies), so its JSON
form is its canonical form: overrides and config are stored as plain JSON values and the
config holds every field of the learner's config (its defaults filled in), so two specs that
train the same thing compare equal.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import jax

import spacemarl.algos  # registers the learners
import spacemarl.envs  # noqa: F401  (registers the environments)
from spacemarl.algos.api import (
    Algorithm,
    config_to_dict,
    make_algorithm,
    make_config,
    registered_algorithms,
)
from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param, validate_fields
from spacemarl.core.registry import make, registered
from spacemarl.core.registry import spec as env_entry
from spacemarl.storage import to_jsonable

Array = jax.Array
SPEC_FORMAT = "spacemarl.run-spec/1"
INT_FIELDS = ("seeds", "updates", "chunk", "log_every", "seed", "eval_episodes", "eval_seed")


def _plain_json(owner: str, value: Any) -> Any:
    """``value`` as plain JSON values (arrays and tuples become lists); refused if not JSON."""
    plain = to_jsonable(value)
    try:
        return json.loads(json.dumps(plain, allow_nan=True))
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"{owner} must hold JSON values (numbers, strings, lists): {error}"
        ) from None


@dataclass(frozen=True)
class RunSpec:
    """One training run: environment × learner × seeds × budget × logging × evaluation.

    Attributes:
        env_id: a registered environment id (``spacemarl envs``).
        algo: a registered learner name (``"a2c"``, ``"dqn"``, ``"ccea"``, …).
        preset: the environment's named scenario (``None``: its default).
        overrides: environment settings (constructor arguments or parameter fields) replacing
            the preset's, e.g. ``{"max_steps": 10, "reward": "global"}``.
        config: the learner's config fields; validated by the learner's config class and
            stored complete (every field, the defaults filled in).
        seeds: seeds trained together (vmapped in one jitted computation).
        updates: the training budget in learner updates (generations for evolution).
        chunk: updates per compiled call; progress, metrics files and checkpoints follow it.
        log_every: learning curves are averaged over blocks of this many updates.
        seed: base seed; seed ``i`` trains with ``jax.random.split(PRNGKey(seed), seeds)[i]``.
        eval_episodes: evaluation episodes per seed (the same episodes for every method).
        eval_seed: seed of the fixed evaluation keys (never used for training).
    """

    env_id: str = param("rover-v0", "registered environment id (spacemarl envs)")
    algo: str = param("ccea", "registered learner")
    preset: str | None = param(None, "named scenario of the environment (default: its default)")
    overrides: Mapping[str, Any] = field(default_factory=dict)
    config: Mapping[str, Any] = field(default_factory=dict)
    seeds: int = param(4, "seeds trained at once (vmapped)", low=1, high=1_000_000)
    updates: int = param(100, "training budget in updates (generations)", low=1, high=10**12)
    chunk: int = param(25, "updates per compiled call (progress, metrics, checkpoints)", low=1)
    log_every: int = param(1, "learning-curve points average this many updates", low=1)
    seed: int = param(0, "base seed of the training keys", low=0, high=2**31 - 1)
    eval_episodes: int = param(
        8, "fixed evaluation episodes per seed (the same for every method)", low=1, high=10**6
    )
    eval_seed: int = param(1234, "seed of the fixed evaluation keys", low=0, high=2**31 - 1)

    def __post_init__(self) -> None:
        owner = "RunSpec"
        for name in INT_FIELDS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{owner}.{name} = {value!r} must be an integer")
        validate_fields(self)  # the ranges of the param() declarations
        known = [entry.env_id for entry in registered()]
        if self.env_id not in known:
            raise ValueError(
                f"{owner}.env_id = {self.env_id!r} is not a registered environment; "
                f"expected one of {known}"
            )
        entry = env_entry(self.env_id)
        if self.preset is not None and self.preset not in entry.presets:
            raise ValueError(
                f"{owner}.preset = {self.preset!r} is not a preset of {self.env_id}; "
                f"expected one of {entry.presets} (or None: {entry.default_preset})"
            )
        if self.algo not in registered_algorithms():
            raise ValueError(
                f"{owner}.algo = {self.algo!r} is not a registered learner; expected one of "
                f"{registered_algorithms()}"
            )
        if not isinstance(self.overrides, Mapping) or not all(
            isinstance(k, str) for k in self.overrides
        ):
            raise ValueError(f"{owner}.overrides = {self.overrides!r} must map names to values")
        if not isinstance(self.config, Mapping):
            raise ValueError(f"{owner}.config = {self.config!r} must map field names to values")
        # the learner's own validation names the field; the stored form is complete and plain
        config = make_config(self.algo, dict(self.config))
        object.__setattr__(self, "config", _plain_json(f"{owner}.config", config_to_dict(config)))
        object.__setattr__(
            self, "overrides", _plain_json(f"{owner}.overrides", dict(self.overrides))
        )

    def learner_config(self) -> Any:
        """The learner's config instance (its frozen dataclass)."""
        return make_config(self.algo, dict(self.config))

    def to_json(self) -> dict[str, Any]:
        """The spec as plain JSON (with a ``format`` tag); :meth:`from_json` inverts it."""
        out: dict[str, Any] = {"format": SPEC_FORMAT}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = dict(value) if isinstance(value, Mapping) else value
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunSpec:
        """Rebuild a spec from :meth:`to_json`; unknown keys and other formats are refused."""
        data = dict(data)
        fmt = data.pop("format", SPEC_FORMAT)
        if fmt != SPEC_FORMAT:
            raise ValueError(f"RunSpec.from_json: format {fmt!r} is not {SPEC_FORMAT!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(
                f"RunSpec.from_json: unknown key(s) {unknown}; expected {sorted(names)}"
            )
        return cls(**data)

    def replace(self, **changes: Any) -> RunSpec:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    def seed_keys(self) -> Array:
        """The training keys ``(seeds, 2)``: one per seed, split from ``PRNGKey(seed)``."""
        return jax.random.split(jax.random.PRNGKey(self.seed), self.seeds)

    def label(self) -> str:
        """A short description: ``"<algo> on <env_id> (<preset>)"``."""
        preset = self.preset or env_entry(self.env_id).default_preset
        return f"{self.algo} on {self.env_id} ({preset})"


def build(spec: RunSpec) -> tuple[MultiAgentEnv[Any, Any], Any, Algorithm[Any]]:
    """The environment, its parameters and the learner of ``spec``.

    Raises:
        ValueError: an override the environment does not know or refuses, a config field the
            learner refuses, or an environment the learner cannot act in (each names it).
    """
    env, params = make(spec.env_id, spec.preset, **spec.overrides)
    return env, params, make_algorithm(spec.algo, env, spec.learner_config())
