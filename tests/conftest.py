"""Shared test fixtures. The localhost-only DDS environment is applied before anything imports rclpy."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flap_ros.ros.dds_env import apply_dds_environment  # noqa: E402

apply_dds_environment()

#: ../shared/data beside the repository (present in CI, absent on a user's machine)
SHARED_DATA = Path(os.environ.get("FLAP_ROS_SHARED_DATA", REPO.parent / "shared" / "data"))
CFD_CASE = SHARED_DATA / "cfd_bumblebee_forward_wabbit"
WING_SHAPES = SHARED_DATA / "wing_shapes"


def require_shared(path: Path) -> Path:
    """Skip the calling test, with the reason, when a shared data path is absent."""
    if not path.exists():
        pytest.skip(f"shared data not present: {path} (tests that need ../shared/data skip without it)")
    return path


@pytest.fixture
def cfd_case() -> Path:
    return require_shared(CFD_CASE)


@pytest.fixture
def wing_shapes() -> Path:
    return require_shared(WING_SHAPES)
