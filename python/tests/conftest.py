"""What the tests share: the project's root, the ``stackplay`` binary the Rust build left,
and a small dataset written by that binary."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENE = str(ROOT / "scenes" / "paper.ron")


def binary() -> str:
    """The CLI: ``STACKPLAY_BIN``, else the release build in ``CARGO_TARGET_DIR`` or
    ``target/``."""
    if "STACKPLAY_BIN" in os.environ:
        return os.environ["STACKPLAY_BIN"]
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    path = target / "release" / "stackplay"
    if not path.exists():
        raise RuntimeError(f"no stackplay binary at {path}: run `cargo build --release` first")
    return str(path)


def cli(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    """Runs the CLI from the project's root."""
    return subprocess.run(
        [binary(), *args], cwd=ROOT, capture_output=True, text=True, check=check
    )


@pytest.fixture(scope="session")
def eval_dataset(tmp_path_factory) -> Path:
    """A policy trained for 300 steps, evaluated 40 timesteps on every object."""
    base = tmp_path_factory.mktemp("eval")
    policy, ds = base / "policy", base / "ds"
    cli("train", "--preset", "accurate", "--steps", "300", "--seed", "1", "--quiet",
        "--out", str(policy))
    cli("eval", "--policy", str(policy), "--steps", "40", "--seed", "2", "--quiet",
        "--out", str(ds))
    return ds


@pytest.fixture(scope="session")
def policy_dir(eval_dataset: Path) -> Path:
    return eval_dataset.parent / "policy"
