#!/usr/bin/env python3
"""Cut the committed MRCLAM slice from the full UTIAS MRCLAM Dataset 6.

Usage (from the workspace root):
    python3 testdata/cut_mrclam_slice.py ../shared/data/mrclam/MRCLAM_Dataset6 \
        testdata/mrclam/MRCLAM_Dataset6_robot1_120s

Barcodes.dat and Landmark_Groundtruth.dat are copied unchanged. Of Robot1_Odometry.dat,
Robot1_Measurement.dat and Robot1_Groundtruth.dat it keeps the `#` header lines and every
data row whose time stamp (first column) is <= t0 + 125 s, t0 being the first odometry
time stamp. Lines are kept byte for byte (CRLF endings, tabs, trailing spaces); times are
compared as exact decimals, not floats.
"""

import sys
from decimal import Decimal
from pathlib import Path

SPAN_S = Decimal(125)
ROBOT_FILES = ["Robot1_Odometry.dat", "Robot1_Measurement.dat", "Robot1_Groundtruth.dat"]
COPIED = ["Barcodes.dat", "Landmark_Groundtruth.dat"]


def is_data(line: bytes) -> bool:
    s = line.strip()
    return bool(s) and not s.startswith(b"#")


def time_of(line: bytes) -> Decimal:
    return Decimal(line.split()[0].decode("ascii"))


def main(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        (dst / name).write_bytes((src / name).read_bytes())
    odometry = (src / "Robot1_Odometry.dat").read_bytes().splitlines(keepends=True)
    t0 = next(time_of(line) for line in odometry if is_data(line))
    cut = t0 + SPAN_S
    for name in ROBOT_FILES:
        lines = (src / name).read_bytes().splitlines(keepends=True)
        kept = [line for line in lines if not is_data(line) or time_of(line) <= cut]
        (dst / name).write_bytes(b"".join(kept))
        rows = sum(1 for line in kept if is_data(line))
        print(f"{name}: {rows} data rows (t <= {cut})")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
