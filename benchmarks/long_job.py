"""A long single-tool job for the memory and speed benchmarks (issue 15): the outer contour
of a block, cut layer by layer and pass by pass, about as long as asked.

    .venv/bin/python benchmarks/long_job.py --minutes 60 -o /tmp/long60.apt
    .venv/bin/python benchmarks/long_job.py --minutes 60 --passes 12 -o /tmp/long60w.apt

The block is 300 x 200 mm, 60 mm high; a 10 mm 3-flute end mill at 1000 mm/min (the
program's feed; design may change it) goes around it counterclockwise (climb milling with
M03) with a radial depth of 2 mm per pass, 3 passes per layer, layers of 1.5 mm axial depth,
entering each layer from outside the block and leaving it upwards. Every lap is about
1 m of path, so a one-hour program is about 60 laps: 20 layers, 30 mm deep, where the
placement finds the wrist 0.05 mm too close to the block (exit 1, 2026-12-17); with
``--passes 12`` (24 mm of radial depth per layer in 12 passes) the same hour is 5 layers,
7.5 mm deep. Written as plain APT that
robomill's reader takes (the tests never run it; it is benchmark input only).
"""

from __future__ import annotations

import argparse
import math

L, B, H = 300.0, 200.0, 60.0     # block, mm
D = 10.0                          # cutter diameter, mm
FEED = 1000.0                     # mm/min
AE, PASSES, AP = 2.0, 3, 1.5      # radial depth, passes per layer, axial depth (mm)


def lap(offset: float) -> list[tuple[float, float]]:
    """The tool centre's rectangle at ``offset`` mm outside the block's side (corners
    without arcs: the contour of a block), counterclockwise from the middle of the front
    edge."""
    r = D / 2 + offset
    x0, y0, x1, y1 = -r, -r, L + r, B + r
    return [(L / 2, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0), (L / 2, y0)]


def job(minutes: float, passes: int = PASSES) -> str:
    lines = ["PARTNO/LONG_CONTOUR", "UNITS/MM",
             f"$$ robomill stock box 0,0,0,{L:g},{B:g},{H:g}",
             "$$ robomill material EN-AW-2007",
             f"CUTTER/{D:g},0,{D / 2:g},0,0,0,40",
             "$$ robomill tool flutes=3 helix=45",
             "LOADTL/1", "SPINDL/RPM,8000,CLW", f"FROM/{L / 2:g},-40,{H + 20:g}"]
    per_lap = 2 * (L + B) + 8 * (D / 2 + AE)  # mm, about
    laps = max(1, int(math.ceil(minutes * FEED / per_lap)))
    n = 0
    layer = 0
    while n < laps:
        layer += 1
        z = H - layer * AP
        for k in range(passes):
            if n >= laps:
                break
            pts = lap(-(k + 1) * AE)  # pass k: the cutting edge (k + 1) a_e inside
            sx, sy = pts[0]
            lines += ["RAPID", f"GOTO/{sx:.3f},{sy - 15:.3f},{H + 5:g}", "RAPID",
                      f"GOTO/{sx:.3f},{sy - 15:.3f},{z:.3f}", f"FEDRAT/MMPM,{FEED:g}",
                      f"GOTO/{sx:.3f},{sy:.3f},{z:.3f}"]
            lines += [f"GOTO/{x:.3f},{y:.3f},{z:.3f}" for x, y in pts[1:]]
            lines += [f"GOTO/{sx:.3f},{sy - 15:.3f},{z:.3f}", "RAPID",
                      f"GOTO/{sx:.3f},{sy - 15:.3f},{H + 5:g}"]
            n += 1
    lines += ["END", "FINI"]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="machining time, about")
    ap.add_argument("--passes", type=int, default=PASSES, help="radial passes per layer")
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args()
    with open(args.output, "w", encoding="utf-8") as f:
        f.write(job(args.minutes, args.passes))


if __name__ == "__main__":
    main()
