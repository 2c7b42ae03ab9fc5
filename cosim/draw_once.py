"""Work matplotlib repeats within one draw of a figure, done once: the same pixels, less CPU.

An axis (:meth:`matplotlib.axis.Axis.draw`) updates its ticks and measures its tick labels, draws
them, then places its label beside them (``_update_label_position``), which updates the same
ticks and measures the same labels again (``_get_tick_boxes_siblings``: the labels of every axis
aligned with this one, by default this one alone) and asks its spine for its extent, which
updates the ticks a third time; nothing between the three changes a tick. A legend
(:meth:`matplotlib.legend.Legend.draw`) asks its box for its extent, then draws it, and every box
of it asks each of its children for its bounding box, again for each of its own ancestors: the
same layout three or four times; nothing in a legend's draw changes a box's size.

:func:`once_per_draw` gives a figure's axes, legends and legend boxes classes that, during their
own draw only, update an axis's ticks once, hand the label's placement the tick-label boxes the
draw measured, and lay out a legend's boxes once (anywhere else, and for labels aligned across
axes with ``Figure.align_xlabels``, matplotlib's own code runs). paper-fig7's figures filled into
their laid-out frames and saved, CPU, best of 9 (bench/bench_figure.py): tracking 0.108 -> 0.095 s,
estimates 0.083 -> 0.071 s; the same files as with matplotlib's own classes
(tests/test_plots_draw_once.py, :func:`matplotlib_classes`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from matplotlib.axis import Axis, XAxis, YAxis
from matplotlib.legend import Legend
from matplotlib.offsetbox import HPacker, OffsetBox, TextArea, VPacker

# matplotlib's type stubs leave out the private methods overridden here
_AxisBase: Any = Any if TYPE_CHECKING else Axis
_OffsetBoxBase: Any = Any if TYPE_CHECKING else OffsetBox
_LegendBase: Any = Any if TYPE_CHECKING else Legend


class _TickBoxesOnce(_AxisBase):
    """An axis whose draw measures its tick labels once (see the module's docstring)."""

    _drawing_with = None  # the renderer of the draw under way, else None
    _drawn_ticks = None   # the ticks that draw updated, for the spine's extent and the label's placement
    _drawn_boxes = None   # the tick-label boxes that draw measured, for its label's placement

    def draw(self, renderer):
        self._drawing_with, self._drawn_boxes, self._drawn_ticks = renderer, None, None
        try:
            super().draw(renderer)
        finally:
            self._drawing_with = self._drawn_boxes = self._drawn_ticks = None

    def _update_ticks(self):
        if self._drawing_with is None:
            return super()._update_ticks()
        if self._drawn_ticks is None:
            self._drawn_ticks = super()._update_ticks()
        return self._drawn_ticks

    def _get_ticklabel_bboxes(self, ticks, renderer):
        boxes = super()._get_ticklabel_bboxes(ticks, renderer)
        if renderer is self._drawing_with:
            self._drawn_boxes = boxes
        return boxes

    def _get_tick_boxes_siblings(self, renderer):
        boxes = self._drawn_boxes
        if boxes is None or renderer is not self._drawing_with or not self._aligned_alone():
            return super()._get_tick_boxes_siblings(renderer)
        self._drawn_boxes = None  # once: the boxes are of the ticks this draw just updated
        return list(boxes[0]), list(boxes[1])

    def _aligned_alone(self) -> bool:
        """Whether the labels this axis's label is placed beside are its own only (no
        ``align_*labels`` joining it to other axes)."""
        groups = self.get_figure(root=False)._align_label_groups
        name = self._get_axis_name()
        return name in groups and list(groups[name].get_siblings(self.axes)) == [self.axes]


class _XAxis(_TickBoxesOnce, XAxis):
    pass


class _YAxis(_TickBoxesOnce, YAxis):
    pass


class _LayoutOnce(_OffsetBoxBase):
    """A box of a legend whose layout (its children's offsets and its own bounding box) is
    computed once a draw of the legend (see :class:`_LegendOnce`), not once per asking parent."""

    _layouts: dict | None = None  # during the legend's draw: {method name: (renderer, result)}

    def _once(self, name: str, compute, renderer):
        memo = self._layouts
        if memo is None:
            return compute(renderer)
        got = memo.get(name)
        if got is None or got[0] is not renderer:
            got = memo[name] = (renderer, compute(renderer))
        return got[1]


class _PackerOnce(_LayoutOnce):
    def _get_bbox_and_child_offsets(self, renderer):
        return self._once("layout", super()._get_bbox_and_child_offsets, renderer)


class _VPacker(_PackerOnce, VPacker):
    pass


class _HPacker(_PackerOnce, HPacker):
    pass


class _TextArea(_LayoutOnce, TextArea):
    def get_bbox(self, renderer):
        return self._once("bbox", super().get_bbox, renderer)


class _LegendOnce(_LegendBase):
    """A legend whose boxes lay themselves out once a draw: :meth:`Legend.draw` asks its box
    for its extent, then draws it, and every box asks each child for its bounding box, again
    for each ancestor; nothing in a legend's draw changes a box's size."""

    def draw(self, renderer):
        boxes = [b for b in _tree(self._legend_box) if isinstance(b, _LayoutOnce)]
        for b in boxes:
            b._layouts = {}
        try:
            super().draw(renderer)
        finally:
            for b in boxes:
                b._layouts = None


def _tree(box) -> list:
    out = [box]
    for c in box.get_children() if isinstance(box, OffsetBox) else ():
        out += _tree(c)
    return out


_ONCE = {XAxis: _XAxis, YAxis: _YAxis, Legend: _LegendOnce, VPacker: _VPacker, HPacker: _HPacker,
         TextArea: _TextArea}
#: the private methods the classes above override: matplotlib's own code (slower, the same
#: figure) where a version of matplotlib does not have all of them
_HOOKS = {Axis: ("_update_ticks", "_get_ticklabel_bboxes", "_get_tick_boxes_siblings", "_get_axis_name",
                 "_update_label_position"),
          OffsetBox: ("_get_bbox_and_child_offsets",), Legend: ()}


#: the matplotlib versions (major, minor) whose draw code the classes above were checked against
#: (tests/test_plots_draw_once.py, with constraints.txt's matplotlib): under any other, what the
#: private methods mean may have changed, and matplotlib's own code draws
VERIFIED = ((3, 11),)


def _verified(version: str) -> bool:
    try:
        return tuple(int(p) for p in version.split(".")[:2]) in VERIFIED
    except ValueError:  # a version string of another form: not one of those checked
        return False


def _hooked(cls) -> bool:
    base = next(b for b in _HOOKS if issubclass(cls, b))
    return all(hasattr(cls, h) for h in _HOOKS[base])


def _handled(fig) -> list:
    """The artists of ``fig`` whose class :func:`once_per_draw` may change."""
    artists = []
    for ax in fig.axes:
        artists += [ax.xaxis, ax.yaxis]
        legend = ax.get_legend()
        if legend is not None and hasattr(legend, "_legend_box"):
            artists += [legend, *_tree(legend._legend_box)]
    return artists


def once_per_draw(fig):
    """``fig`` with its axes measuring their tick labels once a draw and its legends laying out
    their boxes once a draw (the same pixels).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure with its axes and legends made (a legend made later keeps matplotlib's class).

    Returns
    -------
    matplotlib.figure.Figure
        ``fig`` itself; its axis, legend and legend-box objects have the classes of this module
        where matplotlib's version is one they were checked against (:data:`VERIFIED`) and has
        the methods they override (:data:`_HOOKS`); else unchanged.
    """
    import matplotlib

    if not _verified(matplotlib.__version__):
        return fig
    for artist in _handled(fig):
        once = _ONCE.get(type(artist))
        if once is not None and _hooked(type(artist)):
            artist.__class__ = once
    return fig


def matplotlib_classes(fig):
    """``fig`` drawn by matplotlib's own code again: what the tests and bench/bench_figure.py
    compare :func:`once_per_draw` with.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure, :func:`once_per_draw` applied or not.

    Returns
    -------
    matplotlib.figure.Figure
        ``fig`` itself, with the classes :func:`once_per_draw` gave put back to matplotlib's.
    """
    own = {once: mpl for mpl, once in _ONCE.items()}
    for artist in _handled(fig):
        artist.__class__ = own.get(type(artist), type(artist))
    return fig
