"""The notebooks: committed executed (a reader sees figures, tables and the verdict without
running anything), and re-executed here top to bottom in their small mode: every cell that draws
shows an image, no cell fails, and the ablation's figures agree with the committed run files."""

import glob
import json
import os
import re

import nbformat
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NB_DIR = os.path.join(ROOT, "notebooks")
NOTEBOOKS = sorted(glob.glob(os.path.join(NB_DIR, "*.ipynb")))
NOISE = ("Failed to import warp", "Exception ignored in", "Traceback (most recent call last)")


def _draws(cell) -> bool:
  return cell.cell_type == "code" and "plt.show()" in cell.source


def _text(cell) -> str:
  out = []
  for o in cell.get("outputs", []):
    out.append(o.get("text", "") if o.get("output_type") == "stream" else o.get("data", {}).get("text/plain", ""))
  return "".join(out)


def _check_outputs(nb, name, rendering_may_be_missing=False):
  for i, c in enumerate(nb.cells):
    if c.cell_type != "code":
      continue
    errors = [o for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"{name} cell {i}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    # Executed without OSMesa (a machine with only Python; .ci/run installs it), a rendering
    # cell says so in one line instead of drawing its frames; a committed notebook has them all.
    if _draws(c) and not (rendering_may_be_missing and "rendering unavailable:" in _text(c)):
      assert any("image/png" in o.get("data", {}) for o in c.get("outputs", [])), f"{name} cell {i} drew no image"
    for noise in NOISE:
      assert noise not in _text(c), f"{name} cell {i} shows {noise!r} to the reader"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_committed_notebook_holds_its_outputs(path):
  nb = nbformat.read(path, as_version=4)
  nbformat.validate(nb)
  code = [c for c in nb.cells if c.cell_type == "code"]
  assert code and all(c.get("execution_count") for c in code), "commit notebooks executed (all cells)"
  assert any(_draws(c) for c in code)
  _check_outputs(nb, os.path.basename(path))
  assert os.path.getsize(path) < 3_000_000, "keep the committed figures small"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
  """Each notebook executed once in its small mode (parameters for CI)."""
  import nbclient
  cache = {}

  def run(path):
    if path not in cache:
      nb = nbformat.read(path, as_version=4)
      os.environ["MJX_CAPTURE_NB_SMALL"] = "1"
      try:
        nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                resources={"metadata": {"path": NB_DIR}}).execute()
      finally:
        os.environ.pop("MJX_CAPTURE_NB_SMALL", None)
      cache[path] = nb
    return cache[path]
  return run


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_executes_and_every_figure_shows(path, executed):
  _check_outputs(executed(path), os.path.basename(path), rendering_may_be_missing=True)


def _pooled_heldout(folder):
  with open(os.path.join(ROOT, "results", "gpu", folder, "final.json")) as f:
    seeds = json.load(f)["seeds"]
  successes = sum(round(s["success_rate"] * s["episodes"]) for s in seeds)
  episodes = sum(s["episodes"] for s in seeds)
  return successes, episodes


@pytest.mark.slow
def test_ablation_prints_the_gpu_study_from_its_files(executed):
  """The GPU seed study's pooled held-out success, computed here from final.json alone, is what
  the notebook prints for that group (and what docs/results.md quotes: 0.931 vs 0.925)."""
  nb = executed(os.path.join(NB_DIR, "ablation.ipynb"))
  text = "".join(_text(c) for c in nb.cells if c.cell_type == "code")
  line = next(ln for ln in text.splitlines() if "gpu/no_tactile, gpu/tactile" in ln and "pooled success" in ln)
  k_t, n_t = _pooled_heldout("tactile")
  k_n, n_n = _pooled_heldout("no_tactile")
  assert f"with touch {k_t / n_t:.3f} ({k_t}/{n_t}," in line, line
  assert f"without touch {k_n / n_n:.3f} ({k_n}/{n_n}," in line, line
  assert (f"{k_t / n_t:.3f}", f"{k_n / n_n:.3f}") == ("0.931", "0.925")
  # A program with a blind arm (session 8) is one group holding both arms: seeds 0-2 with touch,
  # 3-5 without, pooled from its final.json alone.
  with open(os.path.join(ROOT, "results", "gpu_session8", "horizon_both", "tf32_horizon_both", "final.json")) as f:
    seeds = json.load(f)["seeds"]
  k = [round(s["success_rate"] * s["episodes"]) for s in seeds]
  line = next(ln for ln in text.splitlines() if "(gpu_session8/horizon_both/tf32_horizon_both)" in ln
              and "pooled success" in ln)
  assert f"with touch {sum(k[:3]) / 6000:.3f} ({sum(k[:3])}/6000," in line, line
  assert f"without touch {sum(k[3:]) / 6000:.3f} ({sum(k[3:])}/6000," in line, line
  # The peer runs hold one arm only: listed, and left out of every comparison.
  left_out = re.search(r"left out of every test \(one arm only\): (.*)", text).group(1)
  assert left_out != "none"
  assert "no difference is detected" in text
  # Programs of one cell from other base seeds (issue 16's confirmation) are other replicates:
  # all of their seeds count, and the study's own table pools them by its rule.
  assert not re.search(r"latency_confirm_b \(seed \d\) repeats", text)
  assert not re.search(r"^gpu/(no_)?tactile \(seed \d\) repeats", text, re.M)  # one folder's own seeds
  line = next(ln for ln in text.splitlines() if "latency_confirm_a + latency_confirm_b (pooled)" in ln
              and "pre-registered rule" in ln)
  assert "'does not help'" in line and "10+10 seeds" in line, line
