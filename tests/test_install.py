"""A plain (non-editable) install carries its task files, tracks and vehicle assets."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_install_finds_its_tasks_from_another_folder(tmp_path):
    wheels = tmp_path / "wheels"
    # From a copy without build outputs: a checkout's stale build/lib would hide a missing package-data glob.
    source = tmp_path / "source"
    junk = shutil.ignore_patterns(".*", "build", "*.egg-info", "__pycache__", "runs")
    shutil.copytree(ROOT, source, ignore=junk)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = wheels.glob("warpquad-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("cfg/hover.yaml", "cfg/race_circle.yaml", "cfg/tracks/split_s.yaml", "assets/cf2.xml"):
        assert f"warpquad/{f}" in names, f
    # Every data file of the source tree ships: tasks, tracks (the held-out set too), generator presets, assets.
    package = ROOT / "warpquad"
    data = {
        f"warpquad/{p.relative_to(package).as_posix()}"
        for folder in ("cfg", "assets")
        for p in (package / folder).rglob("*")
        if p.suffix in (".yaml", ".xml")
    }
    assert data <= names, sorted(data - names)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "import warpquad, warp; warp.config.log_level = warp.LOG_WARNING; "
        f"assert warpquad.__file__.startswith({str(site)!r}), warpquad.__file__; "
        "from warpquad.trackgen import PRESETS; assert PRESETS['room']['arena'] == [5.0, 3.0, 2.7], PRESETS; "
        "from warpquad.config import available_tasks; print(available_tasks()); "
        "e = warpquad.make_env('hover', num_envs=8); r = warpquad.make_env('race_splits', num_envs=8); "
        "print(e.num_obs, r.track.name)"
    )
    # The installed copy comes first on the path: the checkout (and its editable install) cannot answer.
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=elsewhere, capture_output=True, text=True, timeout=600, env=env
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    # Every task file of the source tree ships in the wheel.
    shipped = sorted(f.stem for f in (Path(__file__).parents[1] / "warpquad" / "cfg").glob("*.yaml"))
    assert lines[-2] == str(shipped) and "race_circle" in shipped
    assert lines[-1] == "13 split_s"
