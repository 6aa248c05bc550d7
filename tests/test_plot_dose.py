"""docs/plot_dose.py: the dose-response of one regime's axis, levels read from the cells' own
config, the rule applied per level, and cells that differ in more than the level refused."""

import numpy as np
import pytest
from test_science_table import _cell

from docs import plot_dose, science_table
from mjx_capture.config import EnvConfig, RandomizationConfig

FIELD = "randomization.obs_target_delay_steps"


def _env(delay, **more):
  return EnvConfig(tactile=True, randomization=RandomizationConfig(obs_target_delay_steps=delay), **more)


def test_levels_are_read_from_the_configs_sorted_and_drawn_in_milliseconds(tmp_path):
  _cell(tmp_path / "d24", 6, 3, [0.88, 0.89, 0.91, 0.84, 0.84, 0.79], env=_env(24))
  _cell(tmp_path / "d0", 6, 3, [0.97, 0.96, 0.97, 0.98, 0.96, 0.95], env=_env(0))
  _cell(tmp_path / "d48a", 4, 2, [0.80, 0.82, 0.60, 0.62], env=_env(48), seed=100)
  _cell(tmp_path / "d48b", 4, 2, [0.84, 0.78, 0.64, 0.58], env=_env(48), seed=200)
  specs = [str(tmp_path / "d24"), str(tmp_path / "d0"), f"{tmp_path / 'd48a'}+{tmp_path / 'd48b'}"]
  levels = plot_dose.read_levels(specs, FIELD)
  assert [v for v, _, _ in levels] == [0, 24, 48]
  # One control step is the paper's 240 Hz physics step (docs/science.md: 24 steps = 100 ms).
  np.testing.assert_allclose([x for _, x, _ in levels], [0, 100.0, 200.0])
  pooled = levels[2][2]
  np.testing.assert_allclose(pooled.tactile, [0.79, 0.81, 0.83, 0.77])  # the last policies (s - 0.01)
  rows = plot_dose.table(levels, FIELD)
  d, lo, hi = science_table.welch(pooled.tactile, pooled.blind)
  assert rows[-1].startswith("| 48 | 200 |") and f"{d:+.3f} ({lo:+.3f}, {hi:+.3f})" in rows[-1]
  assert rows[-1].endswith(f"| {science_table.verdict(d, lo, hi)} |") and science_table.verdict(d, lo, hi) == "helps"
  out = tmp_path / "dose.png"
  assert plot_dose.main(["--field", FIELD, *specs, "--out", str(out)]) == 0
  assert out.stat().st_size > 10_000


def test_t_interval_matches_scipy():
  xs = [0.81, 0.86, 0.9, 0.78]
  from scipy import stats
  lo, hi = stats.t.interval(0.95, len(xs) - 1, loc=np.mean(xs), scale=stats.sem(xs))
  np.testing.assert_allclose(plot_dose.t_interval(xs), (lo, hi), rtol=1e-12)


@pytest.mark.parametrize("other, words", [
    (dict(env=_env(24, episode_length=400)), "differs from"),
    (dict(env=_env(24), steps=1_000_000), "differs from"),
    (dict(env=_env(0), seed=7), "share the level"),
])
def test_cells_that_are_not_one_axis_are_refused_in_one_line(tmp_path, other, words):
  _cell(tmp_path / "a", 4, 2, [0.9, 0.9, 0.8, 0.8], env=_env(0))
  _cell(tmp_path / "b", 4, 2, [0.9, 0.9, 0.8, 0.8], **other)
  with pytest.raises(SystemExit, match=words) as e:
    plot_dose.main(["--field", FIELD, str(tmp_path / "a"), str(tmp_path / "b")])
  assert str(e.value).startswith("plot_dose.py: ") and "\n" not in str(e.value)


def test_an_unknown_field_or_a_single_level_is_refused(tmp_path):
  _cell(tmp_path / "a", 4, 2, [0.9, 0.9, 0.8, 0.8], env=_env(0))
  _cell(tmp_path / "b", 4, 2, [0.9, 0.9, 0.8, 0.8], env=_env(12))
  with pytest.raises(SystemExit, match="no such field"):
    plot_dose.main(["--field", "randomization.no_such", str(tmp_path / "a"), str(tmp_path / "b")])
  with pytest.raises(SystemExit, match="not a number"):
    plot_dose.main(["--field", "randomization", str(tmp_path / "a"), str(tmp_path / "b")])
  with pytest.raises(SystemExit, match="at least two levels"):
    plot_dose.main(["--field", FIELD, str(tmp_path / "a")])
  with pytest.raises(SystemExit, match="its folder does not exist"):
    plot_dose.main(["--field", FIELD, str(tmp_path / "a"), str(tmp_path / "b"),
                    "--out", str(tmp_path / "no" / "p.png")])


def test_an_arm_of_one_seed_is_refused_in_one_line_not_a_traceback(tmp_path):
  _cell(tmp_path / "a", 3, 1, [0.9, 0.9, 0.8], env=_env(0))
  _cell(tmp_path / "b", 3, 1, [0.9, 0.9, 0.8], env=_env(12))
  with pytest.raises(SystemExit, match="plot_dose.py: the Welch interval needs at least 2 seeds"):
    plot_dose.main(["--field", FIELD, str(tmp_path / "a"), str(tmp_path / "b")])
