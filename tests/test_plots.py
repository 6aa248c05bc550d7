"""docs/plot_seeds.py's pooling of single-seed runs: the band over seeds is built from each
seed's own evaluations, matched by their order, and mixing arms is refused."""

import csv
import json
import os

import numpy as np
import pytest

from docs import plot_seeds
from mjx_capture.config import EnvConfig, RunConfig


def _run(folder, steps, evals, wall_per_step, tactile=True):
  """A single-seed run folder as train.py writes it: config.json, train.csv, eval.csv."""
  os.makedirs(folder)
  with open(os.path.join(folder, "config.json"), "w") as f:
    json.dump(RunConfig(env=EnvConfig(tactile=tactile)).to_dict(), f)
  with open(os.path.join(folder, "train.csv"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["env_steps", "wall_s", "success"])
    for i, s in enumerate(steps):
      w.writerow([s, s * wall_per_step, 0.1 * i])
  with open(os.path.join(folder, "eval.csv"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["env_steps", "wall_s", "success_rate"])
    for s, v in evals:
      w.writerow([s, s * wall_per_step, v])


def test_pooled_seeds_band_their_kth_evaluations_and_stop_at_the_shortest(tmp_path):
  a, b = str(tmp_path / "a"), str(tmp_path / "b")
  # seed a stops at 400; seed b runs on to 600 and evaluates at 403 (a chunk later than a's 400)
  _run(a, [100, 200, 300, 400], [(200, 0.5), (400, 0.9)], 1.0)
  _run(b, [100, 200, 300, 403, 600], [(200, 0.7), (403, 0.8), (600, 0.6)], 2.0)
  run = plot_seeds.pool_runs([a, b])
  assert run["seeds"] == 2 and not run["blind"]
  assert plot_seeds.label(run) == "tactile (40-D), 2 seeds"
  np.testing.assert_allclose(run["eval"], [[0.5, 0.9], [0.7, 0.8]])  # b's 600 dropped
  np.testing.assert_allclose(run["eval_steps"], [200, 401.5])
  np.testing.assert_allclose(run["eval_wall"], [(200 + 400) / 2, (400 + 806) / 2])
  assert run["train"].shape == (2, 4)  # training curves cut to the shorter run
  np.testing.assert_allclose(run["train"][:, 3], [0.3, 0.3])


def test_pooling_refuses_mixed_arms(tmp_path):
  a, b = str(tmp_path / "a"), str(tmp_path / "b")
  _run(a, [100, 200], [(200, 0.5)], 1.0, tactile=True)
  _run(b, [100, 200], [(200, 0.5)], 1.0, tactile=False)
  with pytest.raises(SystemExit, match="mix tactile and non-tactile"):
    plot_seeds.pool_runs([a, b])


def test_a_one_seed_run_keeps_its_evaluation_chunks(tmp_path):
  a = str(tmp_path / "a")
  _run(a, [100, 200, 300], [(300, 0.75)], 1.0)
  (run,) = plot_seeds.load_runs(a)
  assert plot_seeds.label(run) == "tactile (40-D), 1 seed"
  np.testing.assert_allclose(run["eval"], [[0.75]])
  np.testing.assert_allclose(run["eval_steps"], [300])


def test_pooling_refuses_runs_that_do_not_step_alike(tmp_path):
  a, b = str(tmp_path / "a"), str(tmp_path / "b")
  chunk = RunConfig().train.num_envs * RunConfig().train.iters_per_chunk
  _run(a, [chunk, 2 * chunk], [(2 * chunk, 0.5)], 1.0)
  _run(b, [2 * chunk, 4 * chunk], [(4 * chunk, 0.5)], 1.0)  # twice the envs: chunks twice as long
  with pytest.raises(SystemExit, match="do not step alike"):
    plot_seeds.pool_runs([a, b, ""])  # an empty part (a trailing comma) is skipped


def test_a_two_seed_program_draws_its_seeds_evaluated_chunks(tmp_path):
  folder = tmp_path / "seeds"
  folder.mkdir()
  run = RunConfig(env=EnvConfig(tactile=True)).to_dict()
  run["train"]["seeds"] = 2
  with open(folder / "config.json", "w") as f:
    json.dump(run, f)
  with open(folder / "train.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["seed", "env_steps", "wall_s", "success"])
    for s in (100, 200, 300):
      for seed in (0, 1):
        w.writerow([seed, s, s / 10, ""])  # no finished episodes yet: NaN training success
  with open(folder / "eval.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["seed", "env_steps", "wall_s", "success_rate"])
    for s, v in ((200, (0.25, 0.5)), (300, (0.75, 1.0))):
      for seed in (0, 1):
        w.writerow([seed, s, s / 10, v[seed]])
  (run,) = plot_seeds.load_runs(str(folder))
  assert run["seeds"] == 2
  np.testing.assert_allclose(run["eval"], [[0.25, 0.75], [0.5, 1.0]])
  np.testing.assert_allclose(run["eval_steps"], [200, 300])
  np.testing.assert_allclose(run["eval_wall"], [20, 30])
  assert np.isnan(run["train"]).all()


def test_a_folder_that_is_not_a_run_is_refused_in_one_line(tmp_path):
  with pytest.raises(SystemExit, match="is not a run folder"):
    plot_seeds.load_runs(str(tmp_path / "nope"))


def test_time_to_success_curves_are_on_the_launch_clock(tmp_path, capsys):
  """docs/plot_time_to_success.py: each periodic evaluation is placed at the loop's clock plus
  the start's offset, the held-out scores at the end of training; a folder that is not a kept
  start is refused in one line."""
  from docs import plot_time_to_success as tts_plot

  d = tmp_path / "run1_warm"
  d.mkdir()
  (d / "eval.csv").write_text("seed,env_steps,wall_s,success_rate\n0,256000,20.0,0.5\n1,256000,20.0,0.6\n"
                              "0,512000,30.0,0.9\n1,512000,30.0,0.97\n")
  (d / "final.json").write_text(json.dumps({"train_wall_s": 50.0, "env_steps_per_seed": 600000,
                                            "final_episodes": 1000, "seeds": [
                                                {"success_rate": 0.93, "last": {"success_rate": 0.91}},
                                                {"success_rate": 0.96, "last": {"success_rate": 0.95}}]}))
  (d / "start.json").write_text(json.dumps({"cache": "warm", "budget_s": 60.0, "offset_s": 4.0}))
  s = tts_plot.load_start(str(d))
  assert s["curves"] == {0: [(24.0, 0.5), (34.0, 0.9)], 1: [(24.0, 0.6), (34.0, 0.97)]}
  assert s["end_s"] == 54.0 and s["best"] == [0.93, 0.96] and s["last"] == [0.91, 0.95]
  tts_plot.main([str(d), "--out", str(tmp_path / "t.png")])
  assert os.path.getsize(tmp_path / "t.png") > 10_000
  with pytest.raises(SystemExit) as e:
    tts_plot.load_start(str(tmp_path))
  assert "no eval.csv, final.json, start.json" in str(e.value) and "\n" not in str(e.value)


def test_a_train_metric_row_draws_that_column_and_an_unknown_one_is_refused(tmp_path):
  """--train_metric: the column comes per chunk beside the success curves (pooled seeds too),
  and the figure gains a row; a column train.csv lacks is refused in one line."""
  a, b = str(tmp_path / "a"), str(tmp_path / "b")
  _run(a, [100, 200, 300], [(300, 0.75)], 1.0)
  _run(b, [100, 200, 300], [(300, 0.5)], 1.0)
  # train.csv's `success` column (0.1 * chunk) stands in for a loss: any column may be drawn
  (run,) = plot_seeds.load_runs(a, "success")
  np.testing.assert_allclose(run["metric"], [[0.0, 0.1, 0.2]])
  pooled = plot_seeds.pool_runs([a, b], "success")
  np.testing.assert_allclose(pooled["metric"], [[0.0, 0.1, 0.2], [0.0, 0.1, 0.2]])
  plot_seeds.main([a, f"{a},{b}", "--train_metric", "success", "--out", str(tmp_path / "one.png")])
  plot_seeds.main([a, "--out", str(tmp_path / "plain.png")])
  import matplotlib.image as mpimg
  two_rows, one_row = mpimg.imread(tmp_path / "one.png"), mpimg.imread(tmp_path / "plain.png")
  assert two_rows.shape[0] > 1.8 * one_row.shape[0]  # a second row of panels
  with pytest.raises(SystemExit) as e:
    plot_seeds.load_runs(a, "critic_loss")
  assert "no column 'critic_loss'" in str(e.value) and "\n" not in str(e.value)
  # success is 0 in the first chunk: a log axis cannot show it, and says so in one line
  with pytest.raises(SystemExit) as e:
    plot_seeds.main([a, "--train_metric", "success", "--log", "--out", str(tmp_path / "log.png")])
  assert "values <= 0" in str(e.value) and "\n" not in str(e.value)
  with pytest.raises(SystemExit):  # argparse's error: --log alone
    plot_seeds.main([a, "--log", "--out", str(tmp_path / "log.png")])


def test_a_sparse_train_metric_is_drawn_through_its_chunks_with_values(tmp_path):
  """A column blank in chunks without finished episodes (mean_touch, success) is drawn at the
  chunks that have it: the line joins them, blanks neither break it nor warn."""
  import warnings

  a = str(tmp_path / "a")
  _run(a, [100, 200, 300, 400], [(400, 0.75)], 1.0)
  path = os.path.join(a, "train.csv")
  with open(path) as f:
    rows = list(csv.DictReader(f))
  with open(path, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=[*rows[0], "mean_touch"])
    w.writeheader()
    for i, r in enumerate(rows):
      w.writerow({**r, "mean_touch": "" if i % 2 else 2.0 ** i})
  with warnings.catch_warnings():
    warnings.simplefilter("error", RuntimeWarning)  # np.nanmean of an all-blank chunk would warn
    plot_seeds.main([a, "--train_metric", "mean_touch", "--log", "--out", str(tmp_path / "t.png")])
  import matplotlib.pyplot as plt
  ax = plt.gcf().axes[2]  # the metric row's steps panel
  (line,) = ax.get_lines()
  np.testing.assert_allclose(line.get_xdata(), [100e-6, 300e-6])
  np.testing.assert_allclose(line.get_ydata(), [1.0, 4.0])
  assert ax.get_yscale() == "log"
