"""CPU seconds of a per-run figure after its data: paper-fig7's tracking and estimates figures
filled into their laid-out frames (what the plot process of ``pneumo run`` does once the run
hands over its data) and written, through :func:`common.atomic.save_figure` (the project's path)
and through matplotlib's own PNG writer at the same zlib level (``savefig(format="png")``, the
baseline, measured in the same process); and the PNG encoding alone of the drawn canvas, by
Pillow (what matplotlib calls) and by :func:`common.png.encode_rgba`. Best of ``--repeat``
(process CPU time, robust to other processes on the machine); ratios against the baseline.

Run: ``.venv/bin/python bench/bench_figure.py [--repeat 5]``
"""
from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

import numpy as np


def _best(f, repeat: int, setup=None) -> float:
    out = []
    for _ in range(repeat):
        arg = setup() if setup is not None else None
        t = time.process_time()
        f(arg)
        out.append(time.process_time() - t)
    return min(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    from common.atomic import save_figure
    from common.png import encode_rgba
    from cosim import plots
    from cosim.figure_jobs import Columns, Expected
    from cosim.master import Master
    from cosim.scenario import load_scenario

    sc = load_scenario("paper-fig7")
    rec = Master(sc).setup().run().recorder
    cols = Columns.of(rec)
    t = cols.column("t_s")
    expected = Expected(len(t), t[-1])
    switch = sc.controller.switch_time
    frames = {"tracking": lambda p: plots.frame_tracking(expected, p, "t", switch),
              "estimates": lambda p: plots.frame_estimates(expected, p, 2, "t", switch)}
    print(f"paper-fig7, best of {args.repeat} (CPU s); matplotlib {matplotlib.__version__}")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.png"
        for name, frame_of in frames.items():
            def laid_out(frame_of=frame_of):
                fr = frame_of(path)
                fr.lay_out()
                return fr

            def baseline(fr):
                fig = fr.fill(cols)
                fig.savefig(io.BytesIO(), format="png", dpi=plots.SAVE_DPI, pil_kwargs={"compress_level": 1})

            def ours(fr):
                save_figure(fr.fill(cols), path, dpi=plots.SAVE_DPI, tight=False, fast_png=True)

            base = _best(baseline, args.repeat, laid_out)
            mine = _best(ours, args.repeat, laid_out)
            print(f"  {name:9s} fill + save: savefig png {base:.4f}  save_figure {mine:.4f}  "
                  f"ratio {mine / base:.3f}")
            fig = laid_out().fill(cols)
            canvas = FigureCanvasAgg(fig)
            fig.set_dpi(plots.SAVE_DPI)
            canvas.draw()
            rgba = np.asarray(canvas.buffer_rgba())
            h, w = rgba.shape[:2]

            def pillow(_):
                Image.frombuffer("RGBA", (w, h), rgba, "raw", "RGBA", 0, 1).save(
                    io.BytesIO(), format="png", compress_level=1, dpi=(plots.SAVE_DPI,) * 2)

            base = _best(pillow, args.repeat)
            mine = _best(lambda _: encode_rgba(rgba, plots.SAVE_DPI), args.repeat)
            print(f"  {name:9s} PNG encode ({w}x{h} RGBA): Pillow {base:.4f}  encode_rgba {mine:.4f}  "
                  f"ratio {mine / base:.3f}")


if __name__ == "__main__":
    main()
