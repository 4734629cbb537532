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


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--full",
        action="store_true",
        help="run the tests marked full: uncut default training runs (~35 min on 2 CPU cores)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--full"):
        return
    skip = pytest.mark.skip(reason="an uncut default training run: run with --full")
    for item in items:
        if "full" in item.keywords:
            item.add_marker(skip)
