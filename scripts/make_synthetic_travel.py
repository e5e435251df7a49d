"""Make the bundled synthetic motion-analyser curve of the reference breaker's closing.

    python scripts/make_synthetic_travel.py [--seed 2026] [--out DIR]

The curve is pole 1's travel from the open position during the closing of the bundled
``vacuum-breaker`` model with three parameters changed to known "true" values
(:data:`TRUE`: joint friction grown by 30 %, the closing spring relaxed to 1000 N of
preload, a stiffer opening dashpot).  It is simulated by ``toggledyn.simulate`` (the
tabulated engine with the result's channels recorded by the exact kinematics, at
rtol 1e-10) on the analyser's 10 kHz clock — 0 to 50 ms from release, 501 samples, read
off the simulation's own output samples (every other one of 1001), so no
interpolation — and then made to look measured:

* white Gaussian noise, σ = :data:`NOISE_M` (20 µm), drawn with ``numpy``'s
  ``default_rng(seed)``;
* quantisation to the transducer's :data:`RESOLUTION_M` (10 µm steps).

The result is written as ``vacuum-breaker-close-travel.csv`` (``t [ms]``,
``travel [mm]``) into ``src/toggledyn/examples/curves/``; the bundled study
``src/toggledyn/examples/studies/breaker-fit-closing.toml`` fits the three parameters
back from it, starting from the model's values.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import toggledyn as td
from toggledyn.breaker.results import pole_travel
from toggledyn.design.execute import apply_design

#: the parameter values the curve is made with (SI)
TRUE = {"@friction": 1.3, "springs.closing.preload": 1000.0,
        "dampers.dashpot.damping": 2000.0}
#: analyser-like measurement: sampling rate (Hz), white noise (m), quantisation (m)
RATE_HZ, NOISE_M, RESOLUTION_M = 10_000.0, 20e-6, 10e-6
T_END = 0.05
OUT = Path(__file__).resolve().parents[1] / "src" / "toggledyn" / "examples" / "curves"


def synthetic_curve(seed: int, values: dict[str, float] | None = None,
                    noise_m: float = NOISE_M, resolution_m: float = RESOLUTION_M
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(t s, travel m) of pole 1 on the analyser clock, with noise and quantisation."""
    mech = apply_design(td.load_model("vacuum-breaker"), values or TRUE)
    n = round(T_END * RATE_HZ) + 1
    # the breaker's output grid has at least 801 samples: 2n - 1 of them hold the clock
    res = td.simulate(mech, "close", integrator=td.Adaptive(rtol=1e-10, atol=1e-13,
                                                            n_out=2 * n - 1), t_end=T_END)
    clock = np.linspace(0.0, T_END, n)
    idx = np.searchsorted(res.t, clock)  # the output samples; event times are extra
    idx = np.clip(idx, 0, len(res.t) - 1)
    assert np.allclose(res.t[idx], clock, rtol=0, atol=1e-12), "sample clock not found"
    x = res["joint.guide1.coordinate"][idx]
    travel = pole_travel(x, x_open=float(x[0]), x_start=float(x[0]), kind="closing")
    rng = np.random.default_rng(seed)
    noisy = travel + noise_m * rng.standard_normal(n)
    if resolution_m > 0:
        noisy = resolution_m * np.round(noisy / resolution_m)
    return clock, noisy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    t, x = synthetic_curve(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "vacuum-breaker-close-travel.csv"
    lines = ["# synthetic analyser curve of the vacuum-breaker closing, pole 1 travel from "
             "open;", "# made by scripts/make_synthetic_travel.py (seed "
             f"{args.seed}): " + ", ".join(f"{k} = {v:g}" for k, v in TRUE.items()),
             f"# + white noise sd {NOISE_M * 1e6:g} um, quantised to {RESOLUTION_M * 1e6:g} um,"
             f" {RATE_HZ / 1e3:g} kHz", "t [ms],travel [mm]"]
    lines += [f"{ti * 1e3:.1f},{xi * 1e3:.3f}" for ti, xi in zip(t, x, strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {path} ({len(t)} samples)")


if __name__ == "__main__":
    main()
