"""Make the README's images of the reference vacuum breaker (needs matplotlib).

* ``docs/images/vacuum-breaker-drawing.png`` — the drawing position (closed, latched)
  and the assembled start of the closing operation (open, charged), as
  ``toggledyn draw vacuum-breaker --operation close -o vacuum-breaker-drawing.png``
  draws them;
* ``docs/images/vacuum-breaker-close-frame.png`` — one frame of the closing animation
  (``toggledyn animate vacuum-breaker --operation close``), just after the poles touch.

Run from the repository's root::

    python scripts/make_readme_images.py            # both images (about half a minute)
    python scripts/make_readme_images.py --out DIR  # elsewhere
"""

from __future__ import annotations

import argparse
from pathlib import Path

import toggledyn as td
from toggledyn.report.animate import frame_figure
from toggledyn.report.draw import draw_figure
from toggledyn.report.plots import save

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images",
                   help="folder of the images (default: docs/images)")
    p.add_argument("--frame-time", type=float, default=0.0175,
                   help="time of the animation frame, s (default 17.5 ms: after touch)")
    args = p.parse_args(argv)
    mech = td.load_model("vacuum-breaker")
    drawing = args.out / "vacuum-breaker-drawing.png"
    save(draw_figure(mech, operations=["close"]), str(drawing))
    print(f"wrote {drawing}")
    res = td.simulate(mech, "close")
    frame = args.out / "vacuum-breaker-close-frame.png"
    fig = frame_figure(mech, res, args.frame_time)
    save(fig, str(frame))
    print(f"wrote {frame}  (close: {res.status}, frame at {args.frame_time * 1e3:g} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
