"""Animations: frames at the right times, the frames' geometry consistent with the
joints (each body placed from its own channels, the pins still meet), energy bars that
close the books, GIF and HTML written with the frames asked for, a clear error for MP4
without ffmpeg."""

from __future__ import annotations

import builtins
import json
import math
from pathlib import Path

import numpy as np
import pytest

import toggledyn as td

matplotlib = pytest.importorskip("matplotlib")

from toggledyn.energy import ledger  # noqa: E402
from toggledyn.report import animate as an  # noqa: E402
from toggledyn.report import geometry as geo  # noqa: E402


@pytest.fixture(scope="module")
def mech() -> td.Mechanism:
    return td.load_model("fourbar-toggle")


@pytest.fixture(scope="module")
def res(mech: td.Mechanism) -> td.SimulationResult:
    return td.simulate(mech, integrator=td.Adaptive(n_out=201))


def test_frames_follow_the_speed_and_show_the_sample_before_their_time(
        res: td.SimulationResult) -> None:
    span = res.t[-1] - res.t[0]
    times, idx, speed = an.frame_times(res, fps=20.0, speed=0.05)
    assert speed == 0.05
    assert len(times) == math.floor(span / 0.05 * 20.0 + 1e-9) + 1
    np.testing.assert_allclose(np.diff(times), 0.05 / 20.0, rtol=1e-12)
    assert np.all(res.t[idx] <= times + 1e-12)
    nxt = np.minimum(idx + 1, len(res.t) - 1)
    assert np.all((res.t[nxt] > times) | (idx == len(res.t) - 1))
    _, idx2, speed2 = an.frame_times(res, n_frames=5)
    assert len(idx2) == 5
    assert idx2[0] == 0
    assert idx2[-1] == len(res.t) - 1
    assert speed2 == pytest.approx(span * 25.0 / 4)
    with pytest.raises(td.ToggledynError, match="speed must be > 0"):
        an.frame_times(res, speed=0.0)


def test_frame_geometry_keeps_the_pins_together(mech: td.Mechanism,
                                                res: td.SimulationResult) -> None:
    g = an.frame_geometry(mech, res, 7)
    json.dumps(g)  # plain lists only
    assert len(g["frames"]) == 7
    x0, x1, y0, y1 = g["bounds"]
    idx = np.array([f["sample"] for f in g["frames"]])
    poses = geo.result_poses(mech, res, idx)
    for k, fr in enumerate(g["frames"]):
        for poly in fr["bodies"]:
            for x, y in poly:
                assert x0 <= x <= x1
                assert y0 <= y <= y1
        pose_k = {b: tuple(poses[b][k]) for b in poses}
        for j, pin in zip([j for j in mech.joints if isinstance(j, td.Revolute)], fr["pins"],
                          strict=True):
            # both sides of the joint, each from its own body's channels
            pa = geo.point(mech, pose_k, j.a)
            pb = geo.point(mech, pose_k, j.b)
            np.testing.assert_allclose(pa, pb, atol=1e-8)
            np.testing.assert_allclose(pin, pa, atol=1e-12)
    assert g["travel"]["values"][0] == pytest.approx(float(res[g["travel"]["channel"]][0]))


def test_energy_bars_close_the_books(mech: td.Mechanism, res: td.SimulationResult) -> None:
    bars = an.energy_bars(res)
    book = ledger(res, mech)
    assert bars["released"][-1] == pytest.approx(book.total_released, abs=1e-9)
    assert bars["friction"][-1] == pytest.approx(sum(book.friction.values()), abs=1e-9)
    losses = bars["friction"] + bars["impacts"] + bars["dampers"] + bars.get("contacts", 0.0)
    gap = bars["released"] + res.channels["energy.kinetic"][0] - bars["kinetic"] - losses
    assert np.max(np.abs(gap)) < 1e-6


def test_gif_and_html_hold_the_frames(mech: td.Mechanism, res: td.SimulationResult,
                                      tmp_path: Path) -> None:
    from PIL import Image

    gif = tmp_path / "a" / "snap.gif"
    an.animate(mech, res, path=gif, n_frames=3, dpi=25, labels=False)
    with Image.open(gif) as im:
        assert im.n_frames == 3
    html = tmp_path / "snap.html"
    an.animate(mech, res, path=html, n_frames=2, dpi=25, labels=False)
    text = html.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert text.count("data:image/png;base64") == 2


def test_mp4_without_ffmpeg_names_what_to_install(
        mech: td.Mechanism, res: td.SimulationResult, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(an.shutil, "which", lambda _name: None)
    real_import = builtins.__import__

    def no_imageio(name: str, *a: object, **k: object) -> object:
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real_import(name, *a, **k)  # type: ignore[arg-type]
    monkeypatch.setattr(builtins, "__import__", no_imageio)
    out = tmp_path / "snap.mp4"
    with pytest.raises(an.AnimationError, match=r"needs ffmpeg.*apt-get install ffmpeg.*"
                                                r"imageio-ffmpeg"):
        an.animate(mech, res, path=out, n_frames=2)
    assert not out.exists()
    with pytest.raises(an.AnimationError, match=r"unknown animation format 'avi'"):
        an.animate(mech, res, path=tmp_path / "snap.avi", n_frames=2)


def test_animate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from toggledyn.cli import main

    out = tmp_path / "snap.gif"
    assert main(["animate", "fourbar-toggle", "--t-end", "0.01", "--frames", "2", "--dpi",
                 "20", "-o", str(out)]) == 0
    assert out.stat().st_size > 0
    assert "animation" in capsys.readouterr().out
    # bad settings are named before anything is simulated
    assert main(["animate", "fourbar-toggle", "--fps", "0", "-o", str(out)]) == 2
    assert "--fps must be positive" in capsys.readouterr().err
    assert main(["animate", "fourbar-toggle", "-o", str(tmp_path / "snap.avi")]) == 2
    assert "name it .gif or .mp4 or .html" in capsys.readouterr().err
