"""Smoke test of scripts/bench: the quick run finishes and writes its tables (no timed assertions)."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.slow  # every workload once, with its peers: about 70 s in CI
def test_bench_quick(tmp_path):
    r = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "bench"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )  # a hang guard, not a timing
    assert r.returncode == 0, r.stderr[-2000:]
    md = tmp_path / "BENCHMARKS.md"
    assert md.exists()
    text = md.read_text()
    for heading in (
        "## Targets",
        "## 1. The paper's Tables 3 and 4",
        "## 2. Noisy",
        "## 3. Holes",
        "## 4. The real face scan",
        "## 5. Scaling",
        "## 6. Batch throughput",
        "## 7. Closing holes in a mesh",
    ):
        assert heading in text, heading
    assert "FAILED" not in text.split("## 6.")[0], text[:4000]  # batch belongs to a colleague's module
    assert text.count("|---|") >= 8  # the tables
    assert "scripts/bench --quick" in text
    assert "FAILED" not in text.split("## 7.")[1]
    for png in ("table3_profile.png", "scaling.png", "fill_bunny.png", "fill_cut.png"):
        assert (tmp_path / "docs" / "bench" / png).stat().st_size > 1000
