"""A run's `.rrd` holds what was logged: read back through Rerun's catalog on loopback."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtdc_twin import recording, scenario
from dtdc_twin.errors import OutputError
from dtdc_twin.trajectory import Trajectory
from tests.helpers import FIRST_ORDER, run_file


@pytest.fixture(scope="module")
def run_and_file(tmp_path_factory: pytest.TempPathFactory
                 ) -> tuple[scenario.Scenario, Trajectory, Path]:
    sc, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T04.yaml")
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    content = recording.RecordingContent(sc.name, scenario.dump(sc), {"status": tr.status},
                                         versions={"dtdc_twin": "test"})
    recording.write(tr, content, path)
    return sc, tr, path


def test_series_come_back_with_their_values_and_length(
        run_and_file: tuple[scenario.Scenario, Trajectory, Path]) -> None:
    sc, tr, path = run_and_file
    names = ["tracked", "desired", "error", "control", "truth/disturbance",
             "controller/delta_hat"]
    back = recording.read(path, [recording.entity(n) for n in names])
    for name in names:
        t, values = back[recording.entity(name)]
        assert len(t) == sc.n_samples + 1
        np.testing.assert_allclose(t, tr.t, atol=1e-9)
        np.testing.assert_array_equal(values, tr[name])


def test_scenario_text_and_versions_are_stored(
        run_and_file: tuple[scenario.Scenario, Trajectory, Path]) -> None:
    sc, _, path = run_and_file
    text = recording.read_text(path, "/scenario")
    assert scenario.dump(sc) in text
    assert "dtdc_twin test" in recording.read_text(path, "/meta")
    assert "converged" in recording.read_text(path, "/summary")


def test_no_temporary_file_is_left_and_a_failed_write_keeps_the_old_file(
        run_and_file: tuple[scenario.Scenario, Trajectory, Path], tmp_path: Path) -> None:
    sc, tr, path = run_and_file
    assert [p.name for p in path.parent.iterdir()] == ["run.rrd"]
    target = tmp_path / "keep.rrd"
    target.write_bytes(b"earlier output")

    class FailingMidWrite(dict[str, str]):
        def items(self) -> Any:
            raise OSError(28, "No space left on device")

    broken = recording.RecordingContent(sc.name, "", versions=FailingMidWrite())
    with pytest.raises(OutputError, match=r"keep\.rrd: cannot write"):
        recording.write(tr, broken, target)
    assert target.read_bytes() == b"earlier output"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.rrd"]
