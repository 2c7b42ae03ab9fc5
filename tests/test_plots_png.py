"""The per-run figures' PNG encoder (common.png, used by save_figure for fixed-margin figures):
the same pixels and the same chunks as the PNG matplotlib writes through Pillow, only the pixel
data filtered otherwise."""
from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from PIL import Image
from PIL.PngImagePlugin import PngInfo

from common.atomic import save_figure
from common.png import encode_rgba
from cosim import plots
from cosim.figure_jobs import Columns


def _chunks(data: bytes) -> list:
    """The chunks of a PNG file as (type, data), consecutive IDAT chunks joined (one stream)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out: list = []
    p = 8
    while p < len(data):
        (n,) = struct.unpack(">I", data[p:p + 4])
        kind, body = data[p + 4:p + 8], data[p + 8:p + 8 + n]
        assert struct.unpack(">I", data[p + 8 + n:p + 12 + n])[0] == zlib.crc32(kind + body), kind
        if kind == b"IDAT" and out and out[-1][0] == b"IDAT":
            out[-1] = (kind, out[-1][1] + body)
        else:
            out.append((kind, body))
        p += 12 + n
    return out


def _pixels(data: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as im:
        assert im.mode == "RGBA"
        return np.asarray(im).copy()


def _columns(seed: int = 3) -> Columns:
    """A 4 s run's columns as the per-run figures read them (order 2 estimates), seeded noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 4.0, 0.005)
    cols = {"t_s": t, "ref_counts": 1000 + 400 * np.sign(np.sin(t)), "u_dac_V": rng.normal(0, 1, t.size),
            "u_ctrl_V": rng.normal(0, 1, t.size), "dp_Pa": 1e5 * np.sin(3 * t), "dp_cmd_Pa": 1e5 * np.cos(3 * t),
            "P_trace": np.exp(-t) * 1e3}
    cols["beta_counts"] = cols["ref_counts"] + rng.normal(0, 20, t.size)
    for i in (1, 2):
        cols[f"theta_a{i}"] = -0.5 * i + 0.01 * rng.normal(size=t.size)
        cols[f"theta_b{i}"] = 3.0 * i + 0.1 * rng.normal(size=t.size)
    return Columns(cols)


@pytest.mark.parametrize("draw", [
    lambda rec: plots.fig_tracking(rec, "tracking", 2.0),
    lambda rec: plots.fig_estimates(rec, 2, "estimates", 2.0),
    lambda rec: plots.fig_io(rec, "input/output")], ids=["tracking", "estimates", "io"])
def test_a_per_run_figure_has_the_pixels_and_chunks_of_matplotlibs_png(tmp_path, draw):
    fig = draw(_columns())
    ours = save_figure(fig, tmp_path / "f.png", dpi=plots.SAVE_DPI, tight=False, fast_png=True).read_bytes()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=plots.SAVE_DPI, pil_kwargs={"compress_level": 1})
    theirs = buf.getvalue()
    assert ours != theirs  # otherwise this test would compare matplotlib with itself
    mine, ref = _chunks(ours), _chunks(theirs)
    assert [k for k, _ in mine] == [k for k, _ in ref] == [b"IHDR", b"tEXt", b"pHYs", b"IDAT", b"IEND"]
    assert [c for c in mine if c[0] != b"IDAT"] == [c for c in ref if c[0] != b"IDAT"]
    a, b = _pixels(ours), _pixels(theirs)
    assert a.shape == b.shape == (fig.get_figheight() * plots.SAVE_DPI, fig.get_figwidth() * plots.SAVE_DPI, 4)
    assert np.array_equal(a, b)
    assert len(np.unique(a.reshape(-1, 4), axis=0)) > 50  # a drawn figure, not a blank page


@pytest.mark.parametrize("shape", [(1, 1), (7, 3), (64, 129)])
def test_encode_rgba_round_trips_any_pixels(shape):
    rng = np.random.default_rng(11)
    img = rng.integers(0, 256, size=(*shape, 4), dtype=np.uint8)  # noise: every filter difference wraps
    text = {"Software": "test", "Comment": "caf\u00e9"}
    data = encode_rgba(img, 96.0, text)
    assert np.array_equal(_pixels(data), img)
    pillow = io.BytesIO()  # the chunks around the pixels as Pillow writes them (dpi rounded to dots/m)
    info = PngInfo()
    for k, v in text.items():
        info.add_text(k, v)
    Image.fromarray(img, "RGBA").save(pillow, format="png", dpi=(96.0, 96.0), pnginfo=info)
    assert [c for c in _chunks(data) if c[0] != b"IDAT"] == [c for c in _chunks(pillow.getvalue()) if c[0] != b"IDAT"]


@pytest.mark.parametrize("bad", [np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4, 4), np.float32),
                                 np.zeros((0, 4, 4), np.uint8)])
def test_encode_rgba_names_what_it_needs(bad):
    with pytest.raises(ValueError, match=r"\(height, width, 4\) uint8 array"):
        encode_rgba(bad, 100.0)
