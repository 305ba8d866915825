"""``flap-ros render`` (flap_ros.bags.render): the video has the frames and duration of the requested span (gif
read back with Pillow, mp4 with imageio-ffmpeg's reader), and in a render of a tethered hover (body held at the
hover attitude, wings on the insect's hover kinematics) the left wing's image position repeats every wingbeat
while it moves within one."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.bags.render import COLORS, FlightSeries, Renderer, frame_times, render_flight
from flap_ros.core.bee_view import ActivePerturbations
from flap_ros.core.frames import euler_rpy_to_quat
from flap_ros.core.params import load_insect

SIZE = (480, 240)


def tethered_hover(strokes: float, samples_per_stroke: int) -> FlightSeries:
    insect = load_insect()
    T = insect.period_s
    t = np.arange(int(strokes * samples_per_stroke) + 1) * (T / samples_per_stroke)
    ang, _, _ = insect.hover_kinematics.kinematics().evaluate(t)          # (3, N): phi, theta, eta
    wings = np.concatenate([ang.T, ang.T], axis=1)                         # symmetric
    n = t.size
    q = np.repeat(np.asarray(euler_rpy_to_quat(0.0, -math.radians(45.0), 0.0)).reshape(1, 4), n, 0)
    dofs = {k: np.zeros(n) for k in ("x", "y", "z", "roll", "yaw")}
    dofs["pitch"] = np.full(n, -math.radians(45.0))
    return FlightSeries(t, np.zeros((n, 3)), q, wings, None, dofs, ActivePerturbations(), T)


def test_frame_count_and_duration_match_the_span(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    from PIL import Image
    import imageio_ffmpeg

    fl = tethered_hover(4, 10)
    T = fl.period_s
    speed, fps = 0.02, 20.0
    expect = round((3.0 - 1.0) * T * fps / speed)
    assert len(frame_times(1.0 * T, 3.0 * T, fps, speed)) == expect
    g = render_flight(fl, tmp_path / "v.gif", 1.0, 3.0, speed=speed, fps=fps, size_px=SIZE)
    assert g["frames"] == expect and g["duration_s"] == pytest.approx(expect / fps)
    with Image.open(tmp_path / "v.gif") as im:
        assert im.n_frames == expect
        total_ms = 0
        for k in range(im.n_frames):
            im.seek(k)
            total_ms += im.info["duration"]
    assert total_ms == pytest.approx(1000 * expect / fps)
    m = render_flight(fl, tmp_path / "v.mp4", 1.0, 3.0, speed=speed, fps=fps, size_px=SIZE)
    n_frames, secs = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "v.mp4"))
    assert m["frames"] == n_frames == expect
    assert secs == pytest.approx(expect / fps, abs=1.0 / fps)
    with pytest.raises(ValueError, match="outside the recording"):
        render_flight(fl, tmp_path / "w.gif", 1.0, 9.0, size_px=SIZE)
    still = render_flight(fl, tmp_path / "f.png", 2.0, size_px=SIZE)
    assert still["frames"] == 1 and (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match=".mp4, .gif or .png"):
        render_flight(fl, tmp_path / "w.avi", size_px=SIZE)


def _wing_centroid(img: np.ndarray, rgb) -> np.ndarray:
    """Centroid (px) of the pixels of the wing's hue (pure or seen through the translucent stroke plane)."""
    half = img[:, : img.shape[1] // 2].astype(float)                   # the 3D view
    k = int(np.argmax(rgb))
    others = [i for i in range(3) if i != k]
    mask = (half[:, :, k] > 150) & np.all(half[:, :, k][:, :, None] - half[:, :, others] > 100, axis=2)
    ys, xs = np.nonzero(mask)
    assert xs.size > 30, "the wing is not in the image"
    return np.array([xs.mean(), ys.mean()])


def test_wing_image_position_is_periodic_with_the_wingbeat():
    per = 8                                               # frames per wingbeat
    fl = tethered_hover(3, per)
    r = Renderer(fl, (0.0, fl.t_s[-1]), size_px=SIZE, view_m=0.014)
    try:
        track = np.array([_wing_centroid(r.frame(t), COLORS["left_wing"]) for t in fl.t_s[: 2 * per + 1]])
    finally:
        r.close()
    # one wingbeat later the wing is where it was (to a pixel) ...
    assert np.abs(track[per:] - track[:-per]).max() < 1.0
    # ... and within a wingbeat it sweeps across the image
    assert np.ptp(track[:per, 0]) > 20 or np.ptp(track[:per, 1]) > 20
