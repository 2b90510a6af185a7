"""Reading a storage file in a time window (``read_storage(window=...)``,
``read_external_loads(window=...)``): the rows kept are those of the whole file, the
interpolated loads are the same bits, malformed rows are reported as without a window where
the window reads them, and the times and the row count hold outside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tsmc.errors import FileFormatError
from tsmc.io.loads import read_external_loads
from tsmc.io.storage import read_storage

H = "n\nversion=1\nnRows=40\nnColumns=3\ninDegrees=no\nendheader\ntime\ta\tb\n"
"""Header of :func:`_text`: its first data row is on line 8."""


def _text(bad_row: int | None = None, cell: str = "x") -> str:
    rows = [[f"{0.1 * k:.1f}", str(k), str(2 * k)] for k in range(40)]
    if bad_row is not None:
        rows[bad_row][2] = cell
    return H + "".join("\t".join(r) + "\n" for r in rows)


def _storage_files(data_dir: Path) -> list[Path]:
    return sorted(p for p in data_dir.rglob("*") if p.suffix in (".sto", ".mot"))


def test_every_shared_file_in_a_window_is_the_slice_of_the_whole(data_dir):
    """Kept: from two rows before the last sample at or before t0 to two after the first at
    or after t1, values and lines those of the whole file."""
    rng = np.random.default_rng(3)
    files = _storage_files(data_dir)
    assert files
    for path in files:
        whole, header = read_storage(path, to_radians=False)
        times = whole.index.to_numpy()
        if times.size < 2:
            continue
        for t0, t1 in [np.sort(rng.uniform(times[0], times[-1], size=2)),
                       (times[0], times[-1]), (times[0] - 1.0, times[0] - 0.5)]:
            part, part_header = read_storage(path, to_radians=False, window=(t0, t1))
            lo = max(int(np.searchsorted(times, t0, side="right")) - 3, 0)
            hi = min(int(np.searchsorted(times, t1, side="left")) + 3, times.size)
            expected = whole.iloc[lo:hi]
            assert part.index.tolist() == expected.index.tolist(), path
            assert np.array_equal(part.to_numpy(), expected.to_numpy(), equal_nan=True), path
            assert part_header.first_data_line == header.first_data_line + lo, path
            assert part_header.metadata == header.metadata, path


@pytest.mark.parametrize(("cell", "match"), [("x", r":43:3: column 3"),
                                             ("20\t40", r":43: row has 4 fields")])
def test_a_bad_row_is_reported_where_the_window_reads_it(tmp_path, cell, match):
    path = tmp_path / "w.sto"
    path.write_text(_text(bad_row=35, cell=cell))
    data, header = read_storage(path, window=(0.5, 1.5))  # rows 3..17 are kept
    assert data.index[0] == pytest.approx(0.3) and data.index[-1] == pytest.approx(1.7)
    assert header.first_data_line == 8 + 3
    with pytest.raises(FileFormatError, match=match) as whole:
        read_storage(path)
    with pytest.raises(FileFormatError) as windowed:
        read_storage(path, window=(3.3, 3.6))
    assert str(windowed.value) == str(whole.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (_text().replace("3.0\t30", "2.0\t30"), r":38:1: time 2\.0 is before the previous"),
        (_text().replace("nRows=40", "nRows=41"), r"nRows=41 but the file has 40"),
        (_text().replace("3.0\t30\t60\n", "\n3.0\t30\t60\n"), r"blank line"),
    ],
)
def test_times_and_row_count_hold_outside_the_window(tmp_path, text, match):
    path = tmp_path / "w.sto"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        read_storage(path, window=(0.5, 1.0))


def test_windowed_loads_interpolate_to_the_same_bits(data_dir):
    xml = data_dir / "gait2354" / "subject01_walk1_grf.xml"
    whole = read_external_loads(xml)
    t = np.linspace(0.4, 1.6, 73)
    part = read_external_loads(xml, window=(0.4, 1.6))
    assert part.forces[0].time.size < whole.forces[0].time.size
    for a, b in zip(whole.forces, part.forces, strict=True):
        for x, y in zip(a.at(t), b.at(t), strict=True):
            assert x.tobytes() == y.tobytes()
        assert a.at(1.6)[0].tobytes() == b.at(1.6)[0].tobytes()
    filtered = read_external_loads(xml, lowpass_hz=20.0, window=(0.4, 1.6))
    assert filtered.forces[0].time.size == whole.forces[0].time.size


def test_csv_in_a_window_is_the_slice_of_the_whole(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text("time,a,b\n" + "".join(f"{0.1 * k:.1f},{k},{2 * k}\n" for k in range(40)))
    whole, _ = read_storage(path)
    part, header = read_storage(path, window=(1.05, 2.0))  # rows 8..22
    assert part.index.tolist() == whole.index[8:23].tolist()
    assert np.array_equal(part.to_numpy(), whole.to_numpy()[8:23])
    assert header.first_data_line == 2 + 8
