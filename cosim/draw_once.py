"""Work matplotlib repeats within one draw of a figure, done once: the same pixels, less CPU.

An axis (:meth:`matplotlib.axis.Axis.draw`) updates its ticks and measures its tick labels, draws
them, then places its label beside them (``_update_label_position``), which updates the same
ticks and measures the same labels again (``_get_tick_boxes_siblings``: the labels of every axis
aligned with this one, by default this one alone) and asks its spine for its extent, which
updates the ticks a third time; nothing between the three changes a tick. :func:`once_per_draw`
gives a figure's axes a class that, during their own draw only, updates the ticks once and hands
the label's placement the boxes the draw measured (anywhere else, and for labels aligned across
axes with ``Figure.align_xlabels``, matplotlib's own code runs). paper-fig7's figures filled into
their laid-out frames and saved, CPU, best of 9: tracking 0.098 -> 0.092 s, estimates 0.077 ->
0.072 s (tests/test_plots_draw_once.py: the same files as with matplotlib's own axes).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from matplotlib.axis import Axis, XAxis, YAxis

# matplotlib's type stubs leave out the private methods overridden here
_AxisBase: Any = Any if TYPE_CHECKING else Axis


class _TickBoxesOnce(_AxisBase):
    """An axis whose draw measures its tick labels once (see the module's docstring)."""

    _drawing_with = None  # the renderer of the draw under way, else None
    _drawn_boxes = None   # the tick-label boxes that draw measured, for its label's placement

    _drawn_ticks = None   # the ticks that draw updated, for the spine's extent and the label's placement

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


_ONCE = {XAxis: _XAxis, YAxis: _YAxis}
#: the private methods the classes above override: matplotlib's own code (slower, the same
#: figure) where a version of matplotlib does not have all of them
_HOOKS = ("_update_ticks", "_get_ticklabel_bboxes", "_get_tick_boxes_siblings", "_get_axis_name", "_update_label_position")


def once_per_draw(fig):
    """``fig`` (returned) with the axes of its Axes measuring their tick labels once a draw."""
    if not all(hasattr(Axis, h) for h in _HOOKS):
        return fig
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            once = _ONCE.get(type(axis))
            if once is not None:
                axis.__class__ = once
    return fig
