"""The demonstrations curve (benchmarks/demonstrations.py) and its shipped copy in data/evaluations/."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CURVE = ROOT / "data" / "evaluations" / "demonstrations.json"


def _benchmark():
    spec = importlib.util.spec_from_file_location("demonstrations_benchmark", ROOT / "benchmarks" / "demonstrations.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_point_trains_on_its_first_demonstrations_and_validates_on_the_shipped_five(tmp_path):
    bench = _benchmark()
    extra = [tmp_path / f"extra_{s}.json" for s in (100, 101, 102)]
    shipped_val = [f"episode_{k:03d}" for k in range(10, 15)]
    files, split = bench.curve_episodes(5, extra)
    assert [f.stem for f in files] == [f"episode_{k:03d}" for k in range(5)] + shipped_val
    assert [n for n, s in split.items() if s == "train"] == [f"episode_{k:03d}" for k in range(5)]
    files, split = bench.curve_episodes(12, extra)
    train = [n for n, s in split.items() if s == "train"]
    assert train == [f"episode_{k:03d}" for k in range(10)] + ["extra_100", "extra_101"]
    assert [n for n, s in split.items() if s == "validation"] == shipped_val
    assert not set(train) & set(shipped_val)
    with pytest.raises(ValueError, match="14 training demonstrations"):
        bench.curve_episodes(14, extra)


@pytest.mark.skipif(not CURVE.exists(), reason="no curve shipped: benchmarks/demonstrations.py makes it")
def test_the_shipped_curve_ten_point_is_the_shipped_checkpoints_dataset():
    """The 10-demonstration point trains on exactly the dataset the shipped checkpoint was trained
    on (same content hash), so the curve and notebook 04's tables speak of the same data."""
    curve = json.loads(CURVE.read_text())
    shipped = json.loads((ROOT / "data" / "checkpoints" / "picktoplace.json").read_text())
    by_count = {p["demonstrations"]: p for p in curve["points"]}
    assert by_count[10]["dataset_sha256"] == shipped["data_sha256"]
    assert len({p["dataset_sha256"] for p in curve["points"]}) == len(curve["points"])
    actions = [by_count[c]["train_actions"] for c in sorted(by_count)]
    assert actions == sorted(set(actions)), "more demonstrations must mean more training actions"
