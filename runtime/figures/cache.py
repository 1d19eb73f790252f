"""Text measurements shared by every figure a figure worker draws (matplotlib Agg).

matplotlib caches a string's size and its parsed mathtext per renderer, and each figure has
a renderer of its own. ``share()`` makes every Agg renderer of the process use one cache per
dpi and one mathtext parser, which is emptied in a forked child. A size depends only on the
string, the font and the dpi, so the pixels stay the same. ``share()`` patches two private
matplotlib functions, so only the figure worker calls it. If their names moved, it changes
nothing and returns False.
"""

from __future__ import annotations

import functools
import os
from typing import Any

#: entries of each shared cache (a figure measures a few hundred strings)
METRICS_ENTRIES = 16384
MATH_ENTRIES = 2048

_shared = False


def share() -> bool:
    """Share the text caches across this process' Agg renderers; True if they now are."""
    global _shared
    if _shared:
        return True
    try:
        import matplotlib.text as mtext
        from matplotlib.backends import backend_agg
        from matplotlib.mathtext import MathTextParser

        # typed Any: the private names patched here are not in matplotlib's stubs
        text_module: Any = mtext
        parser_class: Any = MathTextParser
        renderer_class: Any = backend_agg.RendererAgg
        metrics_for = text_module._get_text_metrics_function
        parse_cached = parser_class._parse_cached.__wrapped__
        init = renderer_class.__init__
    except (ImportError, AttributeError):
        return False

    class SharedParser(MathTextParser):
        @functools.lru_cache(MATH_ENTRIES)  # noqa: B019  # one parser for the process, as matplotlib's own
        def _parse_cached(self, s, dpi, prop, antialiased, load_glyph_flags):
            return parse_cached(self, s, dpi, prop, antialiased, load_glyph_flags)

    parser = SharedParser("path")         # what RendererAgg makes for itself
    by_dpi: dict = {}

    def renderer_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self.mathtext_parser = parser

    def shared_metrics(renderer, *args, **kwargs):
        if type(renderer) is not backend_agg.RendererAgg:
            return metrics_for(renderer, *args, **kwargs)
        fn = by_dpi.get(renderer.dpi)
        if fn is None:
            fn = by_dpi[renderer.dpi] = _metrics(backend_agg.RendererAgg(1, 1, renderer.dpi))
        return fn

    renderer_class.__init__ = renderer_init
    text_module._get_text_metrics_function = shared_metrics
    if hasattr(os, "register_at_fork"):
        # a parse holds the FT2Font objects it drew from, and a font reads its file through a
        # descriptor a fork shares with its parent: two forks drawing from one font garbled its
        # glyphs (FT_Load_Glyph "invalid outline"). matplotlib empties its font cache in a fork
        # for this reason; the parses go too (the sizes, plain numbers, are kept)
        os.register_at_fork(after_in_child=SharedParser._parse_cached.cache_clear)
    _shared = True
    return True


def _metrics(keeper):
    """A string's (width, height, descent) as measured by ``keeper``, a renderer kept for
    its dpi (Agg measures with the font and the dpi only, not the canvas)."""

    @functools.lru_cache(METRICS_ENTRIES)
    def text_metrics(text, fontprop, ismath, dpi):
        return keeper.get_text_width_height_descent(text, fontprop, ismath)

    return text_metrics
