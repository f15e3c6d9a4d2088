#!/usr/bin/env python3
"""Writes the committed seed corpora fuzz/corpus/<target>/seed-* from the real files.

Run from the repository root:  python3 fuzz/make_seeds.py [SHARED_DATA]
(SHARED_DATA defaults to ../shared/data, as for the tests.)

- mrclam: the five MRCLAM files of a robot (the first 200 odometry rows, the ground
  truth covering them, the first 20 measurements, Barcodes.dat and
  Landmark_Groundtruth.dat unchanged) joined by NUL bytes, for robots 1 and 3 of
  MRCLAM Dataset 6 (CRLF, tabs, headers as they are); plus each file of robot 1 alone.
- tum: the first 100 ground-truth rows of robot 1 as a TUM trajectory (x, y, yaw as a
  quaternion), with LF and with CRLF, and the malformed fixture of vslam-datasets.
- scenario: the default scenario (crates/vslam-sim/scenarios/default.toml), and it with
  a random world, with `steps` instead of `duration`, and with rendered images.
- image_folder: a small folder (32 x 24 camera, 3 frames of one checkerboard PNG,
  odometry, truth) and the same with the default 640 x 480 camera (its PNG the wrong
  size) and without truth.
- ekf: hand-written operation sequences in the target's byte format (see
  fuzz/fuzz_targets/ekf.rs and docs/fuzzing.md), among them five gain-30 predicts that
  take P to ~1e13 followed by an update.

Every seed is small: the whole committed corpus stays under 1 MB.
"""

import math
import os
import struct
import sys
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "..", "shared", "data")
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def write(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "seed-" + name), "wb") as f:
        f.write(data)


def lines(path):
    with open(path, "rb") as f:
        return f.read().splitlines(keepends=True)


def split(ls):
    """(header lines, data lines)."""
    header = [l for l in ls if l.lstrip().startswith(b"#")]
    data = [l for l in ls if not l.lstrip().startswith(b"#") and l.strip()]
    return header, data


def t_of(line):
    return float(line.split()[0])


def mrclam_parts(dataset, robot):
    d = os.path.join(SHARED, "mrclam", dataset)
    oh, od = split(lines(os.path.join(d, f"Robot{robot}_Odometry.dat")))
    mh, md = split(lines(os.path.join(d, f"Robot{robot}_Measurement.dat")))
    gh, gd = split(lines(os.path.join(d, f"Robot{robot}_Groundtruth.dat")))
    odo = od[:200]
    t0, t1 = t_of(odo[0]), t_of(odo[-1])
    truth = [l for l in gd if t0 - 0.1 <= t_of(l) <= t1 + 0.1][:200]
    meas = md[:20]
    barcodes = b"".join(lines(os.path.join(d, "Barcodes.dat")))
    landmarks = b"".join(lines(os.path.join(d, "Landmark_Groundtruth.dat")))
    return [
        b"".join(oh + odo),
        b"".join(mh + meas),
        barcodes,
        b"".join(gh + truth),
        landmarks,
    ]


def mrclam():
    for robot in (1, 3):
        write("mrclam", f"dataset6-robot{robot}", b"\0".join(mrclam_parts("MRCLAM_Dataset6", robot)))
    parts = mrclam_parts("MRCLAM_Dataset6", 1)
    names = ["odometry", "measurement", "barcodes", "groundtruth", "landmarks"]
    for i, name in enumerate(names):
        only = [b""] * 5
        only[i] = parts[i]
        write("mrclam", f"dataset6-robot1-{name}-only", b"\0".join(only))


def tum_lines(n):
    d = os.path.join(SHARED, "mrclam", "MRCLAM_Dataset6")
    _, gd = split(lines(os.path.join(d, "Robot1_Groundtruth.dat")))
    out = [b"# timestamp tx ty tz qx qy qz qw\n"]
    for l in gd[:n]:
        t, x, y, th = l.split()[:4]
        th = float(th)
        out.append(b"%s %s %s 0 0 0 %r %r\n" % (t, x, y, math.sin(th / 2), math.cos(th / 2)))
    return out


def tum():
    ls = tum_lines(100)
    write("tum", "robot1-truth", b"".join(ls))
    write("tum", "robot1-truth-crlf", b"".join(l.replace(b"\n", b"\r\n") for l in ls[:40]))
    fixture = os.path.join(ROOT, "crates", "vslam-datasets", "tests", "fixtures", "malformed.tum")
    with open(fixture, "rb") as f:
        write("tum", "malformed-fixture", f.read())


def scenario():
    with open(os.path.join(ROOT, "crates", "vslam-sim", "scenarios", "default.toml"), "rb") as f:
        default = f.read()
    write("scenario", "default", default)
    write("scenario", "steps", default.replace(b"duration = 120.0", b"steps = 50"))
    room = default[default.index(b"[world]") : default.index(b"# Waypoint following")]
    random_world = b'[world]\nkind = "random"\ncount = 40\nx = [-2.0, 8.0]\ny = [-2.0, 6.0]\nz = [0.3, 2.5]\n\n'
    write("scenario", "random-world", default.replace(room, random_world))
    write("scenario", "images", default + b"\n[images]\n")


def png_gray(width, height, pixel):
    raw = b"".join(b"\0" + bytes(pixel(x, y) for x in range(width)) for y in range(height))

    def chunk(kind, body):
        c = struct.pack(">I", len(body)) + kind + body
        return c + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def image_folder():
    small_camera = (
        b"alpha_u = 40.0\nalpha_v = 40.0\nu0 = 15.5\nv0 = 11.5\nwidth = 32\nheight = 24\n"
        b"sigma_px = 1.0\n[mount]\nx_pr = 0.1\nz_pr = 0.3\nx_tp = 0.02\nz_tp = 0.05\n"
        b"x_ct = 0.03\ny_ct = 0.0\nz_ct = 0.02\n"
    )
    default_camera = (
        b"alpha_u = 500.0\nalpha_v = 500.0\nu0 = 320.0\nv0 = 240.0\nwidth = 640\nheight = 480\n"
        b"sigma_px = 1.0\nmin_depth = 0.1\n"
    )
    frames = b"# t image pan_deg tilt_deg\n0.0 0000.png 0 0\n0.1 0000.png 5.0 -2.5\n0.2 0000.png 10 -5\n"
    odometry = b"# t v omega\r\n0.0 0.2 0.0\r\n0.1 0.2 0.1\r\n0.15 0.25 0.1\r\n"
    truth = b"".join(
        b"%r %r 0.0 0 0 0 %r %r\n" % (0.1 * k, 0.02 * k, math.sin(0.005 * k), math.cos(0.005 * k))
        for k in range(3)
    )
    board = png_gray(32, 24, lambda x, y: 230 if ((x // 6) + (y // 6)) % 2 else 20)
    write("image_folder", "small", b"\0".join([small_camera, frames, odometry, truth, board]))
    write("image_folder", "small-no-truth", b"\0".join([small_camera, frames, odometry, b"", board]))
    write("image_folder", "default-camera-wrong-size", b"\0".join([default_camera, frames, odometry, truth, board]))


def ekf():
    def small(value, exponent):
        """The target's `small()`: exponent byte (−3..3) then an i16 mantissa / 32768."""
        return bytes([exponent + 3]) + unit(value)

    def unit(value):
        return struct.pack("<h", max(-32768, min(32767, int(value * 32768))))

    def scale(exponent):
        return bytes([exponent + 8, 0])

    def psd_identity_like(d, s_exp):
        # k = d columns of a diagonal A (0.5 on the diagonal), scale 10^s_exp, no diagonal.
        out = bytes([d - 1])
        for j in range(d):
            for i in range(d):
                out += unit(0.5 if i == j else 0.0)
        return out + scale(s_exp) + bytes([0])

    start = small(0.0, 0) + small(0.0, 0) + unit(0.0) + psd_identity_like(3, 0)
    # Predict (op 0) with gain 0.3 * 10^2 = 30 on the diagonal, no off-diagonal part,
    # Q = 0.25e-8 I, the robot moved by (0.1, 0, 0.01).
    predict30 = bytes([0]) + unit(0.3) + bytes([2, 0]) + psd_identity_like(3, -8)
    predict30 += small(0.1, 0) + small(0.0, 0) + unit(0.01)
    # Update (op 1), standard form, one observation of dimension 2 on the robot block
    # with H = [[0.5, 0, 0], [0, 0.5, 0]], y = (0.01, -0.02), R = 0.25e-4 I + 1e-6 I.
    update = bytes([1, 0, 0]) + bytes([1, 0]) + bytes([0, 0])
    for j in range(3):  # H column-major
        for i in range(2):
            update += small(0.5 if i == j else 0.0, 0)
    update += small(0.01, 0) + small(-0.02, 0)
    update += psd_identity_like(2, -4)[:-1] + bytes([1]) + scale(-6)
    write("ekf", "five-predicts-then-update", start + predict30 * 5 + update)
    write("ekf", "predict-update", start + predict30 + update)
    # Insert (op 2) a 2-d landmark at (1, 2), component 0 an angle, no sources, added
    # covariance 0.25e-2 I; clone (op 3) the robot's components 0..3; marginalize (op 5)
    # the first added block.
    insert = bytes([2, 1]) + small(0.1, 1) + small(0.2, 1) + bytes([1, 0]) + psd_identity_like(2, -2)
    clone = bytes([3, 0, 0, 3])
    marginalize = bytes([5, 1])
    write("ekf", "insert-clone-marginalize", start + insert + clone + update + marginalize + predict30)


def main():
    mrclam()
    tum()
    scenario()
    image_folder()
    ekf()


if __name__ == "__main__":
    main()
