"""Multi-gate racing (the recipe's stage 3): gate reward, target advance, laps, random-start
resets and the gate observation.

Reward: the quadcopter terms of `quad.py` toward the target gate, plus `gate_bonus` on a pass
without a crash. On a pass the target advances (looping), the potential is re-based on the new
target so that the progress term has no jump; `body_rate` weighs |omega| every step (Swift's
penalty, off by default) and `gate_axis` the distance from the target gate's axis near its plane
(off by default). The observation (written after the reward in
the same kernel) shows the new gate in that step.

Gate rule (`race.gate_mode`):
- 'sphere' (the recipe): a pass is coming within `gate_radius` of the target gate's centre at the
  end of an env step. Nothing else runs.
- 'plane': `gates.py`'s segment test on every physics substep, so a fast drone cannot skip a gate
  between steps. The control launch of each substep first tests the previous substep's segment
  (`prev_pos` -> position; the first substep's is empty, `prev_pos` being where the last step
  left it), and `race_step` tests the last one before it consumes the or-ed `gate_event`: a
  pass of the target gate, or a crash into any gate's frame. At most one pass per env step: the
  next target only becomes one in `race_step` (two passes in one step would need gates closer
  than the 0.4 m a 20 m/s drone flies in 20 ms).

Many tracks (`race.tracks`, `race.generator`): the gate table holds every track, padded to the
longest; each env flies the track of its `track` index, drawn at every reset from the env's RNG
by the curriculum's level weights (`curriculum.py`), and the reward, the gate test, the crash box,
the observation and the spawn all read that track. With one track nothing is drawn, so the runs
of the single-track tasks repeat bit for bit. An open course ends as a success (terminated, not a
crash, not a time-out) when its last gate is passed; its random starts never begin at the last gate.

A test or tool that places the drones by writing `qpos` must write `prev_pos` too (plane mode).

The package, read in this order: `config.py` (the schema and the observation's slots),
`types.py` (the parameter and buffer structs), `reward.py` (reward, gate rule, laps,
termination), `spawn.py` (resets), `observation.py`, `env.py` (the step and reset kernels and
the host env).
"""

from warpquad.tasks.race.config import RACE_SLOTS, RaceConfig, RaceRewardConfig, RaceTaskConfig, TrackGeneratorConfig
from warpquad.tasks.race.env import RaceEnv, race_tracks

__all__ = [
    "RACE_SLOTS",
    "RaceConfig",
    "RaceEnv",
    "RaceRewardConfig",
    "RaceTaskConfig",
    "TrackGeneratorConfig",
    "race_tracks",
]
