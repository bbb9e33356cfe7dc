"""Benchmarks behind one command, ``spacemarl bench env|ccea|learners``.

- :mod:`spacemarl.bench.env`: environment throughput and peak memory per batch size;
- :mod:`spacemarl.bench.ccea`: rover episodes/s and CCEA against the rover-domain lab code,
  CCEA generations/s and where a generation's time goes;
- :mod:`spacemarl.bench.learners`: training throughput of every registered learner through
  the learner protocol;
- :mod:`spacemarl.bench.common`: the machine header, timing, JSON results, formats;
- :mod:`spacemarl.bench.cli`: the command line (also ``python -m spacemarl.bench``).

Nothing is imported here, so that ``python -m spacemarl.bench.env --worker`` (the fresh
process of the memory measurement) loads only what it needs. The protocols and the meaning of
every reported figure are in ``docs/benchmarks.md``.
"""
