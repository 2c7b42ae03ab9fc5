"""CPU seconds of a per-run figure after its data: paper-fig7's tracking and estimates figures
filled into their laid-out frames (what the plot process of ``pneumo run`` does once the run
hands over its data) and written, as matplotlib alone would (the baseline, measured in the same
process, interleaved: a bare canvas, matplotlib's axis and legend classes, ``savefig`` PNG at zlib
level 1) and with each of the project's steps added in turn: the PNG encoded by
:func:`common.png.encode_rgba`, the axes and legends of :mod:`cosim.draw_once`, the figure's own
Agg canvas (:func:`cosim.plots._figure`: one renderer for its layout and its save); and the PNG
encoding alone of the drawn canvas, by Pillow (what matplotlib calls) and by ``encode_rgba``.
Best of ``--repeat`` (process CPU time, robust to other processes on the machine); ratios against
the baseline.

Run: ``.venv/bin/python bench/bench_figure.py [--repeat 9]``
"""
from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

import numpy as np

STEPS = ("matplotlib alone", "+ encode_rgba", "+ draw_once", "+ own canvas (now)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args(argv)

    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase
    from PIL import Image

    from common.atomic import save_figure
    from common.png import encode_rgba
    from cosim import plots
    from cosim.draw_once import matplotlib_classes
    from cosim.figure_jobs import Columns, Expected
    from cosim.master import Master
    from cosim.scenario import load_scenario

    sc = load_scenario("paper-fig7")
    cols = Columns.of(Master(sc).setup().run().recorder)
    t = cols.column("t_s")
    expected = Expected(len(t), t[-1])
    switch = sc.controller.switch_time
    frames = {"tracking": lambda p: plots.frame_tracking(expected, p, "t", switch),
              "estimates": lambda p: plots.frame_estimates(expected, p, 2, "t", switch)}
    print(f"paper-fig7, a frame filled and saved after its layout; best of {args.repeat} (CPU s); "
          f"matplotlib {matplotlib.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.png"
        for name, frame_of in frames.items():
            def laid_out(step: int, frame_of=frame_of):
                fr = frame_of(path)
                if step < 3:
                    FigureCanvasBase(fr.fig)  # matplotlib's default: a renderer per measurement and save
                if step < 2:
                    matplotlib_classes(fr.fig)
                fr.lay_out()
                return fr

            def save(step: int, fr) -> None:
                fig = fr.fill(cols)
                if step == 0:
                    fig.savefig(io.BytesIO(), format="png", dpi=plots.SAVE_DPI, pil_kwargs={"compress_level": 1})
                else:
                    save_figure(fig, path, dpi=plots.SAVE_DPI, tight=False, fast_png=True)

            best = [float("inf")] * len(STEPS)
            for _ in range(args.repeat):
                for step in range(len(STEPS)):  # interleaved: a change of the machine's load hits all
                    fr = laid_out(step)
                    t0 = time.process_time()
                    save(step, fr)
                    best[step] = min(best[step], time.process_time() - t0)
            print(f"  {name}:")
            for step, label in enumerate(STEPS):
                print(f"    {label:20s} {best[step]:.4f} s   ratio {best[step] / best[0]:.3f}")

            fig = laid_out(3).fill(cols)
            fig.canvas.draw()
            rgba = np.asarray(fig.canvas.buffer_rgba())
            h, w = rgba.shape[:2]

            def pillow():
                Image.frombuffer("RGBA", (w, h), rgba, "raw", "RGBA", 0, 1).save(
                    io.BytesIO(), format="png", compress_level=1, dpi=(plots.SAVE_DPI,) * 2)

            enc = [float("inf")] * 2
            for _ in range(args.repeat):
                for k, f in enumerate((pillow, lambda: encode_rgba(rgba, plots.SAVE_DPI))):
                    t0 = time.process_time()
                    f()
                    enc[k] = min(enc[k], time.process_time() - t0)
            print(f"    PNG encode alone ({w}x{h} RGBA): Pillow {enc[0]:.4f} s, encode_rgba {enc[1]:.4f} s, "
                  f"ratio {enc[1] / enc[0]:.3f}")


if __name__ == "__main__":
    main()
