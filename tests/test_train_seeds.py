"""bench/train_seeds.py's results.csv rows: computed from a run's final.json, they match the rows
committed for the GPU runs (written by hand before the script wrote them itself)."""

import csv
import os

import pytest

from bench import train_seeds

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize("agent", ["tactile", "no_tactile"])
def test_result_rows_reproduce_the_committed_rows(agent):
  name = f"learning/gpu_preset/{agent}"
  rows = train_seeds.result_rows(os.path.join(ROOT, "results", "gpu", agent), name, 256)
  with open(os.path.join(ROOT, "bench", "results.csv"), newline="") as f:
    committed = {(r["benchmark"], r["metric"]): r["value"] for r in csv.DictReader(f)
                 if r["benchmark"].startswith(name + "_")}
  assert len(rows) == len(committed) == 3 * 6 + 3
  for bench, n, metric, value in rows:
    # append_rows keeps 6 significant digits; the first GPU study's rows were written out in full.
    assert n == 256 and float(committed[(bench, metric)]) == pytest.approx(value, rel=1e-5), (bench, metric)
