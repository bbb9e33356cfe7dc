"""The one training pipeline: RunSpec → chunked, vmapped, resumable training → evaluation by
one protocol → saved policies that load for any learner.

```python
from spacemarl.pipeline import RunSpec, train, evaluate_policies, save_policies

spec = RunSpec(env_id="corridor-v0", algo="a2c", config={"learning_rate": 3e-3},
               seeds=4, updates=400, chunk=100)
result = train(spec, "runs/corridor-a2c")           # spec.json, metrics.json, checkpoint
evaluation = evaluate_policies(result.algo, result.params, result.policies(),
                               eval_seed=spec.eval_seed, episodes=spec.eval_episodes)
save_policies("runs/corridor-a2c", "a2c", spec, result.policies())
```

Modules: :mod:`~spacemarl.pipeline.spec` (``RunSpec``, ``build``),
:mod:`~spacemarl.pipeline.train` (``train``, checkpoints), :mod:`~spacemarl.pipeline.curves`
(learning curves), :mod:`~spacemarl.pipeline.evaluate` (the evaluation protocol),
:mod:`~spacemarl.pipeline.policies` (save / load / find / record),
:mod:`~spacemarl.pipeline.render` (frames, scripted episodes) and
:mod:`~spacemarl.pipeline.cell` (the runner cell).
"""

from spacemarl.pipeline.curves import learning_curves
from spacemarl.pipeline.evaluate import (
    Evaluation,
    default_score,
    evaluate_heuristic,
    evaluate_policies,
    evaluation_keys,
    scores,
)
from spacemarl.pipeline.policies import (
    LoadedPolicies,
    find_policies,
    load_policies,
    record_policy_episode,
    save_policies,
)
from spacemarl.pipeline.spec import RunSpec, build
from spacemarl.pipeline.train import CHECKPOINT, TrainResult, read_spec, train

__all__ = [
    "CHECKPOINT",
    "Evaluation",
    "LoadedPolicies",
    "RunSpec",
    "TrainResult",
    "build",
    "default_score",
    "evaluate_heuristic",
    "evaluate_policies",
    "evaluation_keys",
    "find_policies",
    "learning_curves",
    "load_policies",
    "read_spec",
    "record_policy_episode",
    "save_policies",
    "scores",
    "train",
]
