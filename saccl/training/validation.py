"""Validation during training: the test-set protocol of ``saccl.evaluation`` on a set saved in the run.

The validation set is ``eval.n_cases`` cases sampled once from the whole source area of the training
scenario with ``eval.seed`` (case ``i`` has the noise seed ``eval.seed + i``). It is written to
``RUN_DIR/validation.json`` as a saccl-testset file, so ``python eval/evaluate.py RUN_DIR
RUN_DIR/validation.json`` reproduces any validation number exactly, and the numbers printed during
training come from the same code (``saccl.evaluation.protocol.evaluate``) as the test-set scores.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from saccl.evaluation.protocol import ALL, EvalConfig, GroupMetrics, TorchActorPolicy, evaluate
from saccl.task.env import EnvConfig
from saccl.task.scenario import Scenario
from saccl.task.testset import TestCase, TestSet, load_testset, save_testset
from saccl.training.config import EvalConfig as ValidationConfig

__all__ = ["VALIDATION_FILE", "validate", "validation_set"]

VALIDATION_FILE = "validation.json"
#: Validation reports success, error, steps and path; the estimate observer would double its cost.
_PROTOCOL = EvalConfig(observer=False, progress=False, keep_paths=False)


def validation_set(scenario: Scenario, cfg: ValidationConfig) -> TestSet:
    """``cfg.n_cases`` cases drawn once from ``scenario`` with a dedicated RNG (``cfg.seed``)."""
    rng = np.random.default_rng(cfg.seed)
    cases = tuple(
        TestCase(id=f"validation-{i:03d}", group=ALL, seed=cfg.seed + i, case=scenario.sample_case(rng))
        for i in range(cfg.n_cases)
    )
    return TestSet("validation", cases, f"validation cases of {scenario.name}, seed {cfg.seed}")


def run_validation_set(run_dir: Path, scenario: Scenario, cfg: ValidationConfig) -> TestSet:
    """The run's saved validation set; a new (or a pre-testset-format) run gets one written."""
    path = Path(run_dir) / VALIDATION_FILE
    if path.is_file():
        return load_testset(path)
    testset = validation_set(scenario, cfg)
    save_testset(testset, path)
    return testset


def validate(actor, testset: TestSet, env_config: EnvConfig) -> GroupMetrics:
    """The deterministic actor (tanh of the mean) on every validation case once."""
    return evaluate(TorchActorPolicy(actor), testset, _PROTOCOL, env_config=env_config).summary()[0]
