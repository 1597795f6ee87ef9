"""Animated GIFs of formation, localization and landing runs (tiny ones)."""

import numpy as np
import pytest
from PIL import Image

from hmas.errors import BackendUnavailableError, InvalidInputError
from hmas.interop.animate import (
    animate_formation,
    animate_landing,
    animate_localization,
    frame_indices,
    mp4_available,
    save_animation,
)


def gif_frames(path):
    with Image.open(path) as im:
        return im.n_frames


def test_frame_indices():
    assert list(frame_indices(5, 10)) == [0, 1, 2, 3, 4]
    idx = frame_indices(1000, 7)
    assert len(idx) == 7 and idx[0] == 0 and idx[-1] == 999
    with pytest.raises(InvalidInputError):
        frame_indices(0, 3)


def test_formation_gif_has_the_requested_frames(tmp_path):
    T = 30
    t = np.linspace(0, 3, T)
    P = np.stack([np.c_[np.cos(t + a), np.sin(t + a), 0 * t] for a in (0, 2, 4)], axis=1)
    out = animate_formation(tmp_path / "formation.gif", t, P, edges=[(0, 1), (1, 2)],
                            references=P[-1], max_frames=6, dpi=40)
    assert out == [tmp_path / "formation.gif"]
    assert gif_frames(out[0]) == 6


def test_localization_and_landing_gifs(tmp_path):
    T = 12
    t = np.linspace(0, 1.1, T)
    agents = np.stack([np.c_[t, 0 * t + 1, 0 * t], np.c_[-t, 0 * t - 1, 0 * t]], axis=1)
    est = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t), 0 * t]
    cov = np.tile(np.diag([0.04, 0.01, 0.01]), (T, 1, 1))
    out = animate_localization(tmp_path / "loc.gif", t, agents, [0.0, 0.0, 0.0],
                               estimates=est, covariances=cov, max_frames=5, dpi=40)
    assert gif_frames(out[0]) == 5
    p = np.c_[t, 0 * t, 2 - t]
    pt = np.c_[t + 0.2 * t, 0 * t, 0 * t]
    out = animate_landing(tmp_path / "land.gif", t, p, pt, phase=["track"] * 6 + ["land"] * 6,
                          max_frames=4, dpi=40)
    assert gif_frames(out[0]) == 4


def test_bad_input_and_mp4_without_ffmpeg(tmp_path):
    with pytest.raises(InvalidInputError, match=r"\(T, 3\)"):
        animate_landing(tmp_path / "x.gif", [0, 1], np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="format"):
        animate_formation(tmp_path / "x.gif", [0], np.zeros((1, 2, 2)), formats=("avi",))
    if not mp4_available():
        import matplotlib.pyplot as plt

        fig = plt.figure()
        with pytest.raises(BackendUnavailableError, match="ffmpeg"):
            save_animation(fig, lambda i: None, 2, tmp_path / "x.mp4")
        # formats=("gif", "mp4") silently writes only the GIF
        out = animate_formation(tmp_path / "y.gif", [0, 1], np.random.default_rng(0).normal(
            size=(2, 2, 2)), formats=("gif", "mp4"), dpi=30)
        assert [p.suffix for p in out] == [".gif"]


def test_formation_gif_per_agent_colors(tmp_path):
    """UAVs / UGVs coloured as in Fig. 2.6; one colour per agent is required."""
    t = np.linspace(0, 1, 5)
    P = np.random.default_rng(1).normal(size=(5, 3, 3))
    out = animate_formation(tmp_path / "c.gif", t, P, colors=["black", "black", "tab:blue"],
                            dpi=30)
    assert gif_frames(out[0]) == 5
    with pytest.raises(InvalidInputError, match="one entry per agent"):
        animate_formation(tmp_path / "d.gif", t, P, colors=["black"])
