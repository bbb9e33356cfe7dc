"""The command line of the benchmarks: ``spacemarl bench env|ccea|learners``.

Each benchmark module supplies ``add_arguments(parser)`` and ``run_from_args(args) -> int``;
this module puts them under one sub-command each, for ``spacemarl bench`` and
``python -m spacemarl.bench`` alike.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

# sub-command -> (module under spacemarl.bench, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "env": ("env", "environment throughput (env-steps/s, agent-steps/s) and peak memory"),
    "ccea": (
        "ccea",
        "rover episodes/s and CCEA vs the rover-domain lab code; CCEA generations/s, time split",
    ),
    "learners": (
        "learners",
        "training throughput of every registered learner (env-steps/s, updates/s, compile s)",
    ),
}


def add_bench_commands(parser: argparse.ArgumentParser) -> None:
    """Add the sub-commands ``env``, ``ccea`` and ``learners`` to ``parser``; each sets
    ``args.bench_run`` to its module's ``run_from_args``."""
    sub = parser.add_subparsers(dest="bench_command", required=True, metavar="BENCHMARK")
    for name, (module_name, summary) in COMMANDS.items():
        module = importlib.import_module(f"spacemarl.bench.{module_name}")
        first_paragraph = (module.__doc__ or summary).strip().split("\n\n")[0]
        p = sub.add_parser(
            name,
            help=summary,
            description=f"{first_paragraph}\n\nProtocol and figures: docs/benchmarks.md.",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(bench_run=module.run_from_args)


def run_bench(args: argparse.Namespace) -> int:
    """Run the benchmark that ``args`` (parsed by :func:`add_bench_commands`) names."""
    return int(args.bench_run(args))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m spacemarl.bench env|ccea|learners …``."""
    parser = argparse.ArgumentParser(
        prog="python -m spacemarl.bench", description="spacemarl benchmarks"
    )
    add_bench_commands(parser)
    return run_bench(parser.parse_args(argv))
