"""Animations of a simulated operation: the mechanism moving, its travel curve with a
moving cursor and the energy bars beside it.

* :func:`frame_times` — which sample of the result each frame shows (real time or slowed);
* :func:`frame_geometry` — the frames' mechanism coordinates as plain, JSON-serializable
  lists (for an HTML/JavaScript animation);
* :func:`animate` — a matplotlib animation, written as GIF (Pillow), MP4 (ffmpeg) or a
  standalone HTML page (matplotlib's ``to_jshtml``).

Positions are the result's own (``body.NAME.x|y|angle`` channels, see
:func:`toggledyn.report.geometry.result_poses`): each frame shows the recorded sample
nearest before its time — nothing is interpolated or solved again.  Energies are the
result's energy series (J).  Nothing here touches the user's pyplot backend.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ToggledynError
from toggledyn.model.elements import Damper, Mechanism, Prismatic, Revolute, Spring
from toggledyn.report import geometry as geo

if TYPE_CHECKING:
    from matplotlib.animation import FuncAnimation

    from toggledyn.result import SimulationResult

__all__ = ["FORMATS", "AnimationError", "animate", "encoder", "energy_bars", "frame_figure",
           "frame_geometry", "frame_times"]

#: file formats :func:`animate` writes
FORMATS = ("gif", "mp4", "html")
#: wall-clock length (s) of an animation whose speed is not given
DEFAULT_DURATION_S = 4.0


class AnimationError(ToggledynError, RuntimeError):
    """An animation cannot be written (unknown format, missing encoder)."""


# ------------------------------------------------------------------------------ timing
def frame_times(result: SimulationResult, *, fps: float = 25.0, speed: float | None = None,
                n_frames: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(frame times s, sample index per frame, speed) of an animation of ``result``.

    ``speed``: simulated seconds per wall-clock second (1 = real time, 0.01 = slowed
    100×); None: the whole motion lasts :data:`DEFAULT_DURATION_S` s.  ``n_frames``
    overrides the number of frames (the speed then follows from ``fps``).  Each frame
    shows the last recorded sample at or before its time.
    """
    if not fps > 0:
        raise ToggledynError(f"fps must be > 0, got {fps!r}")
    t = np.asarray(result.t, float)
    span = float(t[-1] - t[0])
    if n_frames is not None:
        if n_frames < 1:
            raise ToggledynError(f"n_frames must be >= 1, got {n_frames!r}")
        n = int(n_frames)
        speed = span * fps / max(n - 1, 1) if span > 0 else 1.0
    else:
        if speed is None:
            speed = span / DEFAULT_DURATION_S if span > 0 else 1.0
        if not speed > 0:
            raise ToggledynError(f"speed must be > 0 (1 = real time), got {speed!r}")
        n = max(math.floor(span / speed * fps + 1e-9) + 1, 2)
        if n > 5000:
            raise ToggledynError(f"{n} frames at speed {speed:g} and {fps:g} fps: raise the "
                                 "speed or lower the fps (at most 5000 frames)")
    times = t[0] + np.minimum(np.arange(n) * speed / fps, span) if n > 1 else t[:1].copy()
    if n > 1 and n_frames is not None:
        times = np.linspace(t[0], t[-1], n)
    idx = np.clip(np.searchsorted(t, times + 1e-15 * max(span, 1.0), side="right") - 1,
                  0, len(t) - 1)
    return times, idx, float(speed)


# ------------------------------------------------------------------------------ energies
def energy_bars(result: SimulationResult) -> dict[str, np.ndarray]:
    """The energy bars of the animation (J, at every sample): ``released`` V(0) − V(t)
    by springs, loads and gravity (energy held in compliant contacts included in V),
    ``kinetic``, and the losses to date: ``friction``, ``impacts``, ``dampers``,
    ``contacts`` (dissipated in compliant contacts) — with the kinetic energy at the start
    the books read released + T(0) = kinetic + losses."""
    ch = result.channels
    z = np.zeros_like(result.t)
    V = ch["energy.potential"]
    out = {"released": V[0] - V, "kinetic": ch["energy.kinetic"],
           "friction": ch.get("energy.friction", z),
           "impacts": ch.get("energy.impact", z)}
    d = ch.get("energy.dissipated", z)
    out["dampers"] = d - d[0]
    if "energy.contact" in ch:
        c = ch["energy.contact"]
        out["contacts"] = c - c[0]
    return out


# ------------------------------------------------------------------------------ geometry
def _body_polygon(mech: Mechanism, poses: dict[str, geo.Pose], name: str,
                  kind: str, names: list[str], s: float) -> list[list[float]]:
    b = mech.body(name)
    if kind in ("bar", "plate"):
        return [geo.point(mech, poses, f"{name}.{n}").tolist() for n in names]
    if kind == "block":
        from toggledyn.report.draw import _block_axis

        c = geo.point(mech, poses, f"{name}.{names[0]}")
        u = _block_axis(mech, poses, name)
        v = np.array([-u[1], u[0]])
        w, h = 2.5 * s, 1.3 * s
        return [(c + u * w + v * h).tolist(), (c - u * w + v * h).tolist(),
                (c - u * w - v * h).tolist(), (c + u * w - v * h).tolist()]
    return [geo.point(mech, poses, f"{b.name}.cg").tolist()]


def frame_geometry(mech: Mechanism, result: SimulationResult, n_frames: int = 60, *,
                   fps: float = 25.0, speed: float | None = None) -> dict[str, Any]:
    """The mechanism's coordinates in each frame of an animation, as plain lists.

    ``n_frames`` frames evenly spread over the motion; with ``speed`` (simulated s per
    wall-clock s) the frames follow from ``fps`` instead.  Returns a JSON-serializable
    dict (lengths in m, time in s, energies in J)::

        {"model", "operation", "length_unit": "m", "time_unit": "s", "fps", "speed",
         "bounds": [xmin, xmax, ymin, ymax],      # every point over every frame
         "bodies":   [{"name", "shape": "bar"|"plate"|"block"|"point", "closed",
                       "locked", "color"}],
         "pins":     [{"name"}],                    # revolute joints
         "guides":   [{"name"}],                    # prismatic joints
         "springs":  [{"name", "role"}], "dampers": [{"name"}],
         "contacts": [{"name"}],
         "ground":   [{"name", "xy": [x, y], "pivot": bool}],
         "travel":   {"channel", "unit", "t": [...], "values": [...]},   # all samples
         "energy":   {"names": [...], "max": float},
         "frames":   [{"t", "sample",
                       "bodies":   [[[x, y], ...], ...],   # outline per body, in order
                       "pins":     [[x, y], ...],
                       "guides":   [[[x, y], [x, y]], ...],  # guide line ends
                       "springs":  [[[x, y], [x, y]], ...], "spring_force": [N, ...],
                       "dampers":  [[[x, y], [x, y]], ...],
                       "contacts": [[[x, y], [x, y]], ...],
                       "travel": float, "energy": [J, ...]}]}

    ``bodies`` outlines: a ``bar`` is a segment between the body's two extreme points, a
    ``plate`` the convex hull of its points (closed), a ``block`` a slider rectangle.
    """
    from toggledyn.report.draw import _BODY_COLORS

    times, idx, speed_ = frame_times(result, fps=fps, speed=speed,
                                     n_frames=None if speed is not None else n_frames)
    poses_all = geo.result_poses(mech, result, idx)
    S = geo.size(mech)
    s = 0.012 * S
    locked = _locked(mech, result)
    outlines = {b.name: geo.body_outline(b.points) for b in mech.bodies}
    revs = [j for j in mech.joints if isinstance(j, Revolute)]
    pris = [j for j in mech.joints if isinstance(j, Prismatic)]
    springs = [f for f in mech.forces if isinstance(f, Spring)]
    dampers = [f for f in mech.forces if isinstance(f, Damper)]
    travel_name, travel = _travel(result)
    bars = energy_bars(result)
    pivots = {r for j in revs for r in (j.a, j.b) if r.startswith("ground.")}
    frames = []
    allxy: list[list[float]] = []
    for k, (tk, ik) in enumerate(zip(times, idx, strict=True)):
        poses = {b: tuple(map(float, poses_all[b][k])) for b in poses_all}
        P = lambda ref, poses=poses: geo.point(mech, poses, ref).tolist()  # noqa: E731
        bodies = [_body_polygon(mech, poses, b.name, *outlines[b.name], s)  # type: ignore[arg-type]
                  for b in mech.bodies]
        guides = []
        for j in pris:
            u = geo.guide_axis(mech, poses, j.name)
            g, sl = np.array(P(j.guide)), np.array(P(j.slider))
            v = np.array([-u[1], u[0]])
            base = g + v * float(v @ (sl - g))
            guides.append([(base - u * 0.15 * S).tolist(), (base + u * 0.15 * S).tolist()])
        sp = [[P(f.a), P(f.b)] for f in springs]
        fr = {
            "t": float(tk), "sample": int(ik), "bodies": bodies,
            "pins": [P(j.a) for j in revs], "guides": guides, "springs": sp,
            "spring_force": [float(result.channels[f"spring.{f.name}.force"][ik])
                             if f"spring.{f.name}.force" in result.channels else None
                             for f in springs],
            "dampers": [[P(f.a), P(f.b)] for f in dampers],
            "contacts": [[P(c.a), P(c.b)] for c in mech.contacts],
            "travel": float(travel[ik]),
            "energy": [float(v[ik]) for v in bars.values()],
        }
        frames.append(fr)
        for poly in bodies:
            allxy.extend(poly)
        allxy.extend(fr["pins"])
        for seg in sp:
            allxy.extend(seg)
    allxy.extend([list(map(float, v)) for v in mech.ground.values()])
    A = np.array(allxy, float)
    lo, hi = A.min(axis=0), A.max(axis=0)
    m = 0.05 * float(np.max(hi - lo)) + 2 * s
    return {
        "model": result.model or mech.name, "operation": result.operation,
        "length_unit": "m", "time_unit": "s", "fps": float(fps), "speed": speed_,
        "bounds": [float(lo[0] - m), float(hi[0] + m), float(lo[1] - m), float(hi[1] + m)],
        "bodies": [{"name": b.name, "shape": outlines[b.name][0] if outlines[b.name][0]
                    != "none" else "point", "closed": outlines[b.name][0] in ("plate", "block"),
                    "locked": b.name in locked, "color": _BODY_COLORS[i % len(_BODY_COLORS)]}
                   for i, b in enumerate(mech.bodies)],
        "pins": [{"name": j.name} for j in revs],
        "guides": [{"name": j.name} for j in pris],
        "springs": [{"name": f.name, "role": f.role} for f in springs],
        "dampers": [{"name": f.name} for f in dampers],
        "contacts": [{"name": c.name} for c in mech.contacts],
        "ground": [{"name": k, "xy": [float(v[0]), float(v[1])],
                    "pivot": f"ground.{k}" in pivots} for k, v in mech.ground.items()],
        "travel": {"channel": travel_name, "unit": _unit_of(travel_name, result),
                   "t": [float(x) for x in result.t], "values": [float(x) for x in travel]},
        "energy": {"names": list(bars), "unit": "J",
                   "max": float(max(np.max(np.abs(v)) for v in bars.values()))},
        "frames": frames,
    }


def _locked(mech: Mechanism, result: SimulationResult) -> set[str]:
    try:
        return set(mech.operation(result.operation).locked) if result.operation else set()
    except ToggledynError:
        return set()


def _travel(result: SimulationResult) -> tuple[str, np.ndarray]:
    name = result.output if result.output and result.output in result.channels else "theta"
    return name, np.asarray(result[name], float)


def _unit_of(name: str, result: SimulationResult) -> str:
    if name == "theta":
        return result.coordinate_unit
    return "rad" if name.endswith(".angle") else "m"


def _display(name: str, result: SimulationResult, y: np.ndarray) -> tuple[np.ndarray, str]:
    unit = _unit_of(name, result)
    if unit == "rad":
        return np.degrees(y), "deg"
    return y * 1e3, "mm"


# ------------------------------------------------------------------------------ animation
def encoder(fmt: str) -> tuple[Any, dict[str, Any]]:
    """The matplotlib writer class and rc settings for ``fmt`` (``"gif"``: Pillow,
    ``"mp4"``: ffmpeg from the PATH or the imageio-ffmpeg package); raises
    :class:`AnimationError` naming what to install when the encoder is missing."""
    from matplotlib import animation

    if fmt == "gif":
        try:
            import PIL  # noqa: F401
        except ImportError:  # pragma: no cover - matplotlib depends on Pillow
            raise AnimationError("writing a GIF needs Pillow: pip install pillow") from None
        return animation.PillowWriter, {}
    if fmt == "mp4":
        exe = shutil.which("ffmpeg")
        if exe is None:
            try:
                import imageio_ffmpeg  # type: ignore[import-not-found]

                exe = imageio_ffmpeg.get_ffmpeg_exe()
            except Exception:
                exe = None
        if exe is None:
            raise AnimationError(
                "writing an MP4 needs ffmpeg, which was not found: install it (Debian/Ubuntu:"
                " apt-get install ffmpeg; macOS: brew install ffmpeg; conda: conda install "
                "ffmpeg) or the Python package imageio-ffmpeg (pip install imageio-ffmpeg); "
                "or write a .gif or .html animation instead")
        return animation.FFMpegWriter, {"animation.ffmpeg_path": exe}
    raise AnimationError(f"unknown animation format {fmt!r}; use one of {', '.join(FORMATS)}")


def animate(mech: Mechanism, result: SimulationResult, *, path: str | Path | None = None,
            fps: float = 25.0, speed: float | None = None, fmt: str | None = None,
            n_frames: int | None = None, dpi: float = 80.0, labels: bool = True,
            figsize: tuple[float, float] = (11.0, 5.6)) -> FuncAnimation:
    """An animation of ``result`` (a simulation of ``mech``): the mechanism (left), the
    operation's travel against time with a moving cursor (right, top) and the energy
    bars — released by the springs, kinetic, friction, impacts, dampers, contacts (J) —
    (right, bottom).

    Parameters
    ----------
    mech, result: the mechanism and its simulated operation (:func:`toggledyn.simulate`).
    path: write the animation there (the file appears only when complete); None: only
        return it (display it in Jupyter with ``anim.to_jshtml()``).
    fps: frames per second of the animation.
    speed: simulated seconds per wall-clock second — 1 real time, 0.1 slowed ten times;
        None: the whole motion lasts 4 s.
    fmt: ``"gif"`` (Pillow), ``"mp4"`` (needs ffmpeg) or ``"html"`` (a standalone page,
        frames embedded); default: from the suffix of ``path``.
    n_frames: number of frames (overrides ``speed``).
    dpi: resolution of the frames (dots per inch of ``figsize``).
    labels: name the parts and show the springs' state in each frame.

    Returns the :class:`matplotlib.animation.FuncAnimation` (its figure on an Agg canvas).
    Raises :class:`AnimationError` for an unknown format or a missing encoder (naming
    what to install).
    """
    from matplotlib.animation import FuncAnimation

    if path is not None and fmt is None:
        fmt = Path(path).suffix.lstrip(".").lower()
        if not fmt:
            raise AnimationError(f"{path}: no file suffix; name the file .gif, .mp4 or .html")
    if fmt is not None and fmt not in FORMATS:
        raise AnimationError(f"unknown animation format {fmt!r}; use .gif, .mp4 or .html")
    writer_rc: tuple[Any, dict[str, Any]] | None = None
    if path is not None and fmt in ("gif", "mp4"):
        writer_rc = encoder(fmt)  # fail before drawing any frame
    _, idx, speed_ = frame_times(result, fps=fps, speed=speed, n_frames=n_frames)
    fig, update = _scene(mech, result, idx, speed_, fps, labels, figsize)
    anim = FuncAnimation(fig, update, frames=len(idx), interval=1000.0 / fps, blit=False,
                         repeat=True)
    if path is not None:
        _write(anim, update, len(idx), Path(path), fmt, fps, dpi,  # type: ignore[arg-type]
               writer_rc)
        anim._draw_was_started = True  # rendered (by the writer loop): no "deleted" warning
    return anim



def _scene(mech: Mechanism, result: SimulationResult, idx: np.ndarray, speed_: float,
           fps: float, labels: bool, figsize: tuple[float, float]) -> tuple[Any, Any]:
    """The animation's figure and its ``update(k)`` drawing frame ``k`` (sample
    ``idx[k]``); the figure is laid out on the first frame."""
    from toggledyn.report.draw import draw, new_figure

    poses_all = geo.result_poses(mech, result, idx)
    fl = _free_lengths(mech, result)
    geom = frame_geometry(mech, result, n_frames=len(idx)) if len(idx) else None
    limits = tuple(geom["bounds"]) if geom else None  # type: ignore[index]

    fig = new_figure(figsize, layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=(1.35, 1.0))
    ax_m = fig.add_subplot(gs[:, 0])
    ax_t = fig.add_subplot(gs[0, 1])
    ax_e = fig.add_subplot(gs[1, 1])
    name, travel = _travel(result)
    y, unit = _display(name, result, travel)
    t_ms = np.asarray(result.t) * 1e3
    ax_t.plot(t_ms, y, color="C0", lw=1.2)
    ax_t.set_xlabel("t [ms]", fontsize=8)
    ax_t.set_ylabel(f"{name} [{unit}]", fontsize=8)
    ax_t.tick_params(labelsize=7)
    ax_t.grid(True, alpha=0.3)
    cursor = ax_t.axvline(t_ms[0], color="C3", lw=1.0)
    (dot,) = ax_t.plot([t_ms[0]], [y[0]], "o", color="C3", ms=4)
    bars = energy_bars(result)
    names = list(bars)
    vmax = max(float(np.max(v)) for v in bars.values())
    vmin = min(0.0, min(float(np.min(v)) for v in bars.values()))
    colors = ["0.2", "C0", "C1", "C3", "C4", "C5"][: len(names)]
    rects = ax_e.bar(names, [float(bars[n][0]) for n in names], color=colors)
    ax_e.set_ylim(vmin * 1.05, vmax * 1.12 if vmax > 0 else 1.0)
    ax_e.set_ylabel("energy [J]", fontsize=8)
    ax_e.tick_params(labelsize=7)
    ax_e.grid(True, axis="y", alpha=0.3)
    values = [ax_e.text(r.get_x() + r.get_width() / 2, 0, "", ha="center", va="bottom",
                        fontsize=6) for r in rects]
    slow = f"slowed {1 / speed_:.3g}×" if speed_ < 1 else (
        "real time" if abs(speed_ - 1) < 1e-9 else f"sped up {speed_:.3g}×")
    fig.suptitle(f"{result.model or mech.name} — {result.operation}   ({slow}, {fps:g} fps)",
                 fontsize=10)

    def update(k: int) -> list[Any]:
        ik = int(idx[k])
        poses = {b: tuple(map(float, poses_all[b][k])) for b in poses_all}
        ax_m.clear()
        draw(mech, ax_m, pose=poses, labels=labels, free_lengths=fl,  # type: ignore[arg-type]
             limits=limits, title=f"t = {result.t[ik] * 1e3:7.3f} ms")  # type: ignore[arg-type]
        cursor.set_xdata([t_ms[ik], t_ms[ik]])
        dot.set_data([t_ms[ik]], [y[ik]])
        for r, txt, n in zip(rects, values, names, strict=True):
            v = float(bars[n][ik])
            r.set_height(v)
            txt.set_position((r.get_x() + r.get_width() / 2, max(v, 0.0)))
            txt.set_text(f"{v:.3g}")
        return [cursor, dot, *rects, *values]

    # lay the figure out once (on the first frame), then keep it: every frame has the
    # same axes, and the constrained layout costs more than drawing the frame
    update(0)
    fig.canvas.draw()
    fig.set_layout_engine("none")
    return fig, update


def frame_figure(mech: Mechanism, result: SimulationResult, t_s: float, *,
                 labels: bool = True, figsize: tuple[float, float] = (11.0, 5.6)) -> Any:
    """One frame of :func:`animate` as a figure: the mechanism at the last sample at or
    before ``t_s`` (s), the travel cursor and the energy bars at that time."""
    t = np.asarray(result.t, float)
    k = int(np.clip(np.searchsorted(t, t_s, side="right") - 1, 0, len(t) - 1))
    n = len(t)
    idx = np.unique(np.concatenate([[0, n - 1], [k]])).astype(int)  # bounds from both ends
    fig, update = _scene(mech, result, idx, 1.0, 25.0, labels, figsize)
    update(int(np.nonzero(idx == k)[0][0]))
    fig.suptitle(f"{result.model or mech.name} — {result.operation}", fontsize=10)
    return fig

def _free_lengths(mech: Mechanism, result: SimulationResult) -> dict[str, float]:
    fl = result.settings.get("free_lengths") if isinstance(result.settings, dict) else None
    if isinstance(fl, dict) and fl:
        return {str(k): float(v) for k, v in fl.items()}
    return geo.first_free_lengths(mech)


def _write(anim: FuncAnimation, update: Any, n: int, path: Path, fmt: str, fps: float,
           dpi: float, writer_rc: tuple[Any, dict[str, Any]] | None) -> None:
    import matplotlib

    from toggledyn.fileio import atomic_write

    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "html":
        with matplotlib.rc_context({"animation.embed_limit": 200.0,
                                    "savefig.dpi": dpi}):
            html = anim.to_jshtml(fps=fps, default_mode="loop")
        page = ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>toggledyn "
                "animation</title></head><body>\n" + html + "\n</body></html>\n")
        atomic_write(str(path), lambda tmp: Path(tmp).write_text(page, encoding="utf-8"))
        return
    assert writer_rc is not None
    cls, rc = writer_rc

    def frames(tmp: str) -> None:  # each frame drawn once (Animation.save draws twice)
        writer = cls(fps=fps)
        with writer.saving(anim._fig, tmp, dpi):  # type: ignore[attr-defined]
            for k in range(n):
                update(k)
                writer.grab_frame()
    with matplotlib.rc_context(rc):
        atomic_write(str(path), frames)


def describe_formats() -> Sequence[str]:
    """The formats :func:`animate` can write on this machine (mp4 only with ffmpeg)."""
    out = ["gif", "html"]
    try:
        encoder("mp4")
        out.insert(1, "mp4")
    except AnimationError:
        pass
    return out
