"""Shared fixtures: everything runs on the Warp CPU device."""

from __future__ import annotations

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no per-module load lines


@pytest.fixture(scope="session")
def hover_env():
    import warpquad

    return warpquad.make_env("hover", num_envs=64, device="cpu")


@pytest.fixture(scope="session")
def cf2():
    from warpquad.vehicle import load_vehicle

    return load_vehicle("cf2")
