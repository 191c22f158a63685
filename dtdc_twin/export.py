"""`dtdc-twin export`: a recording's time series as one table (Parquet or CSV) for pandas,
polars or a spreadsheet."""

from __future__ import annotations

from pathlib import Path

import pyarrow.csv
import pyarrow.parquet

from dtdc_twin import recording
from dtdc_twin.errors import OutputError
from dtdc_twin.output import atomic_path, check_writable

#: The table formats, by the output's suffix.
FORMATS = (".parquet", ".csv")


def check_output(out: str | Path) -> Path:
    """`out` as an export target: a writable path ending in one of `FORMATS`."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise OutputError(f"--out {out}: must end in {' or '.join(FORMATS)}")
    return check_writable(out, out.suffix, "--out")


def export(rrd: str | Path, out: str | Path) -> int:
    """Write the series of the recording `rrd` (`recording.series_table`: ``sim_time`` [s],
    then ``<series>/<channel>`` columns) to `out`, Parquet or CSV by its suffix, atomically;
    returns the number of rows."""
    out = check_output(out)
    table = recording.series_table(rrd)
    with atomic_path(out) as tmp:
        if out.suffix == ".parquet":
            pyarrow.parquet.write_table(table, tmp)
        else:
            pyarrow.csv.write_csv(table, tmp)
    return int(table.num_rows)
