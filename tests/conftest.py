"""Test-session settings: wandb stays offline and local, generated data goes to a session temp dir."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import pytest

# wandb freezes its settings at the first init in a process: set them before anything imports it.
_SESSION_TMP = Path(tempfile.mkdtemp(prefix="dynfly-tests-"))
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("WANDB_DIR", str(_SESSION_TMP / "wandb"))
os.environ.setdefault("WANDB_CACHE_DIR", str(_SESSION_TMP / "wandb-cache"))
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("DYNFLY_DATA_DIR", str(_SESSION_TMP / "data"))
warnings.filterwarnings("ignore", message=".*LeafSpec.*", category=FutureWarning)

REPO_ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = REPO_ROOT / "conf"


@pytest.fixture(scope="session")
def session_tmp() -> Path:
    return _SESSION_TMP


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT
