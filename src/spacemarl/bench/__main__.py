"""``python -m spacemarl.bench env|ccea|learners`` (the same as ``spacemarl bench``)."""

from spacemarl.bench.cli import main

raise SystemExit(main())
