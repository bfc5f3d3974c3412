"""The experiment's summary (benchmarks/eval_generalisation.py --summarise): mean and spread over seeds, and
the "> 2x spread" verdicts the docs quote."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench():
    pytest.importorskip("torch")
    sys.path.insert(0, str(BENCH))
    try:
        yield importlib.import_module("eval_generalisation")
    finally:
        sys.path.remove(str(BENCH))


def _result(tmp_path: Path, run: str, pinhole_d1: float, kb_d1: float) -> str:
    path = tmp_path / f"{run}.json"
    rows = [{"set": "pinhole", "d1": pinhole_d1, "abs_rel": 0.3}, {"set": "kb200", "d1": kb_d1, "abs_rel": 0.4}]
    path.write_text(json.dumps({"weights": f"runs/exp_w3/{run}", "rows": rows, "texture_scale": None}))
    return str(path)


def test_seeds_are_grouped_and_only_differences_beyond_twice_the_spread_count(bench, tmp_path):
    paths = [_result(tmp_path, "dac_s0", 0.50, 0.40), _result(tmp_path, "dac_s1", 0.52, 0.42),
             _result(tmp_path, "persp_s0", 0.51, 0.20), _result(tmp_path, "persp_s1", 0.53, 0.22)]
    long = bench.summarise(paths)
    # pinhole: +0.01 against spreads of 0.014 -> no; kb200: -0.20 against 0.014 -> yes
    assert "| persp | pinhole | d1 | 2 | 0.520 | 0.014 | +0.010 | no |" in long
    assert "| persp | kb200 | d1 | 2 | 0.210 | 0.014 | -0.200 | yes |" in long
    wide = bench.summarise_wide(paths).splitlines()
    assert wide[0].startswith("| method | seeds | pinhole δ1 | pinhole AbsRel | kb200 δ1")
    assert wide[2].startswith("| dac | 2 | 0.510 ± 0.014 |")
    assert "| 0.210 ± 0.014* |" in wide[3] and "| 0.520 ± 0.014 |" in wide[3]


def test_one_seed_has_no_spread_to_judge_by(bench, tmp_path):
    paths = [_result(tmp_path, "dac_s0", 0.5, 0.4), _result(tmp_path, "persp_s0", 0.6, 0.1)]
    assert "| persp | kb200 | d1 | 1 | 0.100 | nan | -0.300 | n/a (one seed) |" in bench.summarise(paths)
    wide = bench.summarise_wide(paths)
    assert "*" not in wide and "nan" not in wide  # one seed: the mean alone, no "± nan"
    assert "| persp | 1 | 0.600 | 0.300 | 0.100 | 0.400 |" in wide
