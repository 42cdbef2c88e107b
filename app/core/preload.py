"""Import at start-up what request and job threads would import lazily (issue 16, item 12).

The service imports heavy modules inside functions so that ``wheelpoly --help`` and the CLI
stay fast. In the server that is a hazard: two request threads importing the same module for
the first time can see it *partially initialised* (a 500 "partially initialized module
'pandas'" after a restart with two workers, on the first growth-map requests). So the
lifespan imports, once and in one thread, every module that the code reachable from
requests and jobs imports inside a function — found by reading the source
(:func:`lazy_imports`, an AST walk of the service packages), not by a list that would drift
— plus :data:`EXTRA`, modules that third-party code itself imports on first use, and the
one numba kernel an upload runs (numba imports its own modules when it loads a kernel).
``tests/app/test_errors_hardening.py`` checks that after start-up the requests of every route
and a forecast job import nothing new.
"""

from __future__ import annotations

import ast
import importlib
import logging
import time
from functools import lru_cache
from pathlib import Path

log = logging.getLogger("wheelpoly")

APP = Path(__file__).resolve().parents[1]
CORE = APP.parent / "wheelpoly_core"
#: Packages whose code runs in request threads or job threads (not the CLI).
PACKAGES = (
    *(APP / p for p in ("api", "core", "db", "jobs", "plots", "schemas", "services", "web")),
    CORE,
)
#: Imported on first use by third-party code (found by the test above).
EXTRA = (
    "pandas",
    "scipy.stats",
    "scipy.signal",
    "scipy.special",
    "plotly.graph_objects",
    "plotly.io",
    "plotly.io._json",
    "multipart",
    "python_multipart",
    "pyarrow.pandas_compat",
    "pyarrow.vendored.version",
    "anyio._core._fileio",
    "orjson",
    "plotly.colors",
    "narwhals._interchange.dataframe",
    "fsspec.implementations.local",
    "fsspec.implementations.chained",  # the sample store's local filesystem
)


def warm_up_figures() -> None:
    """Build and serialise one figure with every trace type and layout part the figure
    builders use: plotly imports its trace and layout classes on first attribute access."""
    import numpy as np
    import plotly.graph_objects as go

    from app.plots._common import axis, base_layout, line_trace

    x = np.arange(8.0)
    fig = go.Figure(
        data=[
            line_trace(x, x, name="s", line={"color": "#c62828"}, marker={"size": 4}),
            line_trace(np.arange(3000.0), np.arange(3000.0), name="gl", yaxis="y2",
                       line={"width": 1}, marker={"size": 2}),
            {"type": "bar", "x": x, "y": x, "marker": {"color": "#757575"}},
            {"type": "heatmap", "z": [[1.0, 2.0]], "colorbar": {"title": {"text": "dB"}}},
            {"type": "scatterpolar", "r": x, "theta": x, "line": {"color": "#2e7d32"}},
        ],
        layout=base_layout(
            "warm-up", xaxis=axis("x"), yaxis=axis("y"),
            yaxis2=axis("y2", overlaying="y", side="right"),
            polar={"radialaxis": {"title": {"text": "r"}}, "angularaxis": {"rotation": 90}},
            shapes=[{"type": "line", "x0": 0, "x1": 1, "y0": 0, "y1": 0,
                     "line": {"dash": "dot"}}],
            annotations=[{"text": "a", "x": 0, "y": 0, "showarrow": False}],
        ),
    )  # fmt: skip
    fig.add_hline(y=1.0, line_dash="dash", annotation_text="limit")
    fig.add_shape(type="rect", x0=0, x1=1, y0=0, y1=1)
    fig.add_annotation(text="b", x=1, y=1)
    fig.update_layout(legend={"orientation": "h"})
    fig.to_json()


def _imports_inside_functions(tree: ast.AST) -> set[str]:
    found: set[str] = set()
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module)
                # ``from pkg import sub`` may name a submodule
                found.update(f"{node.module}.{a.name}" for a in node.names if a.name != "*")
    return found


@lru_cache(maxsize=1)
def lazy_imports() -> tuple[str, ...]:
    """Module names imported inside functions of the service packages and of
    ``wheelpoly_core`` (sorted)."""
    names: set[str] = set()
    for pkg in PACKAGES:
        for path in sorted(pkg.rglob("*.py")):
            try:
                tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            except (OSError, SyntaxError):  # pragma: no cover - a broken checkout
                continue
            names |= _imports_inside_functions(tree)
    return tuple(sorted(names))


def preload(extra: tuple[str, ...] = EXTRA) -> list[str]:
    """Import :func:`lazy_imports` and *extra* now; returns the names that were modules.

    A name that is not a module (``from m import function``) or an optional dependency that
    is not installed (``distributed`` without Dask configured is still imported: it is a
    dependency) is skipped."""
    t0 = time.perf_counter()
    done = []
    import sys
    import types

    for name in (*lazy_imports(), *extra):
        parent, _, attr = name.rpartition(".")
        value = getattr(sys.modules.get(parent), attr, None) if parent else None
        if value is not None and not isinstance(value, types.ModuleType):
            continue  # ``from parent import attr`` names a function, class or constant
        try:
            importlib.import_module(name)
        except ImportError:
            continue
        except Exception as exc:  # pragma: no cover - a module failing at import
            log.warning("preload of %s failed: %s: %s", name, type(exc).__name__, exc)
            continue
        done.append(name)
    try:
        warm_up_figures()
    except Exception as exc:  # pragma: no cover - a figure request would report it
        log.warning("figure warm-up failed: %s: %s", type(exc).__name__, exc)
    try:  # the order-tracking kernel of every recording upload: compiled (or loaded from
        # the numba cache) here, not in a request thread, with numba's own lazy imports
        import numpy as np

        from wheelpoly_core.axlebox import angle_resample

        angle_resample(np.arange(8.0), np.arange(8.0) / 4.0, 2, 4)
    except Exception as exc:  # pragma: no cover - the upload would report it
        log.warning("kernel warm-up failed: %s: %s", type(exc).__name__, exc)
    log.debug("preloaded %d modules in %.2f s", len(done), time.perf_counter() - t0)
    return done


def freeze_heap() -> int:
    """Collect, then move every object the process holds into the garbage collector's
    permanent generation (:func:`gc.freeze`); returns how many were frozen.

    Called at the end of a process's start-up (the service's lifespan, ``wheelpoly
    run-jobs``): the imports, the preloaded modules and the warmed caches are ≈ 400 000
    objects that every full (generation 2) collection walked, 200–300 ms of a worker's GIL in
    the middle of an upload campaign (docs/decisions/fleet.md, "Full collections"). Frozen
    objects are still freed when their reference count drops to zero; only cycles among them
    are not collected (the start-up's objects live as long as the process anyway).
    """
    import gc

    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
