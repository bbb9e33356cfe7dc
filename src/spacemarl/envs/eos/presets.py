"""The seven EOS scenarios of seed 001 (SPEC §2's table) and the registry factory."""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

from spacemarl.core.params import check_value, split_settings
from spacemarl.envs.eos.env import EOSEnv, EOSParams, derive_max_steps

PRESETS: tuple[str, ...] = (
    "single",
    "indirect-independent",
    "indirect-partial",
    "indirect-full",
    "direct-2-heterogeneous",
    "direct-3-homogeneous",
    "direct-3-heterogeneous",
)

COVERAGE: dict[str, tuple[float, float]] = {
    "12.5-25": (0.125, 0.25),  # the seed's best, the default
    "25-50": (0.25, 0.5),
    "75": (0.75, 0.75),  # a constant 75 %
}


def preset_settings(preset: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Constructor settings and parameter fields of a preset.

    The single-agent tuning stage used R1; the multi-agent scenarios use R2, the seed's most
    successful reward (every scenario takes ``reward=`` as an override).
    """
    table: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
        "single": ({"n_satellites": 1, "layout": "single", "observation": "independent"}, {}),
        "indirect-independent": (
            {"n_satellites": 2, "layout": "single", "observation": "independent", "reward": "r2"},
            {},
        ),
        "indirect-partial": (
            {"n_satellites": 2, "layout": "single", "observation": "partial", "reward": "r2"},
            {},
        ),
        "indirect-full": (
            {"n_satellites": 2, "layout": "single", "observation": "full", "reward": "r2"},
            {},
        ),
        "direct-2-heterogeneous": (
            {
                "n_satellites": 2,
                "layout": "parallel",
                "observation": "partial",
                "reward": "r2",
                "allowed_actions": (
                    ("capture", "downlink", "noop"),
                    ("capture", "transfer_left", "noop"),
                ),
            },
            {"gs_segment": 0},
        ),
        "direct-3-homogeneous": (
            {
                "n_satellites": 3,
                "layout": "single",
                "observation": "partial",
                "reward": "r2",
                "allowed_actions": "all",
            },
            {},
        ),
        "direct-3-heterogeneous": (
            {
                "n_satellites": 3,
                "layout": "parallel",
                "observation": "partial",
                "reward": "r2",
                "allowed_actions": "all",
            },
            {"gs_segment": 1},
        ),
    }
    if preset not in table:
        raise ValueError(f"eos: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs, param_kwargs = table[preset]
    return dict(env_kwargs), dict(param_kwargs)


CONSTRUCTOR_ARGS = tuple(p for p in inspect.signature(EOSEnv.__init__).parameters if p != "self")
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(EOSParams))


def make_eos(preset: str = "single", **overrides: Any) -> tuple[EOSEnv, EOSParams]:
    """Build an EOS preset; ``overrides`` may set constructor arguments or parameter fields.

    ``coverage="12.5-25" | "25-50" | "75"`` sets ``min_coverage``/``max_coverage`` to one of the
    seed's coverage settings. Without an explicit ``max_steps``, the time limit follows
    ``capture_cap_factor`` (:func:`~spacemarl.envs.eos.env.derive_max_steps`).
    """
    env_kwargs, param_kwargs = preset_settings(preset)
    coverage = overrides.pop("coverage", None)
    if coverage is not None:
        if coverage not in COVERAGE:
            raise ValueError(
                f"eos: coverage = {coverage!r} is not allowed; expected one of {tuple(COVERAGE)}"
            )
        param_kwargs["min_coverage"], param_kwargs["max_coverage"] = COVERAGE[coverage]
    extra_env, extra_params = split_settings(
        "eos", overrides, CONSTRUCTOR_ARGS, PARAM_FIELDS, also="coverage"
    )
    env_kwargs.update(extra_env)
    param_kwargs.update(extra_params)
    factor: Any = param_kwargs.get("capture_cap_factor")
    number = isinstance(factor, int | float) and not isinstance(factor, bool)
    if number:  # its declared range first: the time limit derived from it must be computable
        declared = {f.name: f for f in dataclasses.fields(EOSParams)}["capture_cap_factor"]
        check_value("EOSParams", "capture_cap_factor", factor, dict(declared.metadata))
    if env_kwargs.get("max_steps") is None and number and float(factor) > 0:
        probe = EOSEnv(**env_kwargs)
        env_kwargs["max_steps"] = derive_max_steps(
            probe.layout, probe.n_segments, probe.segment_length, float(factor)
        )
    env = EOSEnv(**env_kwargs)
    return env, env.make_params(**param_kwargs)
