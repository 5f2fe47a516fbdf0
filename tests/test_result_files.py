"""The committed result files under ``results/`` and what ``results/README.md`` says of them: every CPU a file
records is named in the README's row for that file, and a file that records none is called unknown there."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

RESULTS = Path(__file__).resolve().parents[1] / "results"

# README row (its first cell) -> the files it describes
ROWS: dict[str, list[str]] = {
    "`baselines/rvo_gap_N{n}_K{k}.json`": ["baselines/rvo_gap_N*_K*.json"],
    "`bench.json`": ["bench.json"],
    "`bench_maddpg.json`": ["bench_maddpg.json"],
    "`compare/N{n}_K{k}_{dynamics}.json`": ["compare/N*_K*_*.json"],
    "`compare/reference_N{n}_K3_holonomic.json`, `compare/safety_{vo,min}_N{n}_K3_holonomic.json`":
        ["compare/reference_*.json", "compare/safety_*.json"],
    "`compare/deviation_{setting}_N3_K3_holonomic.json`": ["compare/deviation_*_N3_K3_holonomic.json"],
    "`motion/N{n}_K{k}_{dynamics}.json`": ["motion/N*_K*_*.json"],
    "`training/<run>/`": ["training/*/"],
    "`experiments/<run>/`": ["experiments/*/"],
}


def recorded_cpu(path: Path) -> str | None:
    """The CPU model a result file (or a training run folder's ``versions.json``) records, or None."""
    if path.is_dir():
        versions = path / "versions.json"
        return json.loads(versions.read_text()).get("cpu") if versions.exists() else None
    data = json.loads(path.read_text())
    machine = data.get("machine") or data.get("provenance", {}).get("machine") or {}
    return machine.get("cpu")


def readme_rows() -> dict[str, str]:
    rows = {}
    for line in (RESULTS / "README.md").read_text().splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split(" | ")]
        if len(cells) == 3 and cells[0] not in ("file", "---"):
            rows[cells[0]] = cells[1]
    return rows


@pytest.mark.parametrize("row", sorted(ROWS))
def test_results_readme_names_the_cpu_of_every_file(row: str) -> None:
    cell = readme_rows()[row]
    files = [path for pattern in ROWS[row] for path in sorted(RESULTS.glob(pattern))]
    assert files, f"no result files for the README row {row}"
    cpus = {recorded_cpu(path) for path in files}
    for cpu in cpus - {None}:  # the whole name: "Intel(R) Xeon(R) Processor" is not found in "... Processor @ 2.00GHz"
        assert re.search(re.escape(cpu) + r"(?! @)", cell), f"results/README.md row {row}: {cpu!r} (recorded by a file) is not named"
    if None in cpus:
        assert "unknown CPU" in cell, f"results/README.md row {row}: some files record no CPU"
    else:
        assert "unknown CPU" not in cell, f"results/README.md row {row}: every file records its CPU"


def test_every_result_file_is_described_by_a_readme_row() -> None:
    described = {path for patterns in ROWS.values() for pattern in patterns for path in RESULTS.glob(pattern)}
    files = {path for pattern in ("baselines/*.json", "*.json", "compare/*.json", "motion/*.json", "training/*/",
                                        "experiments/*/")
             for path in RESULTS.glob(pattern)}
    assert files <= described, f"result files without a README row: {sorted(map(str, files - described))}"
    assert set(ROWS) <= set(readme_rows())
