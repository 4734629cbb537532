"""Playing a race checkpoint as a user does, for the learning tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def play_race_checkpoint(checkpoint: Path, out: Path, episodes: int = 100) -> dict:
    """`play.py --checkpoint C --steps 1200 --episodes N --json OUT`: the 24 s rollout from the
    track's start pose and N deterministic random-start episodes; returns play.py's JSON."""
    cmd = [sys.executable, "play.py", "--checkpoint", str(checkpoint), "--device", "cpu"]
    cmd += ["--steps", "1200", "--episodes", str(episodes), "--json", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text())
