"""Figures of the comparison, sweep and replay tools: bar charts, sweep lines, mission
snapshots, animated GIFs.

matplotlib is imported inside the functions (the Agg backend unless one is already chosen),
so importing this module costs nothing and headless runs need no display.  Every function
closes the figures it creates.
"""

from __future__ import annotations

from pathlib import Path

METHOD_COLOURS = {'proposed': '#1b9e77', 'am1': '#7570b3', 'am2': '#d95f02'}
_FALLBACK = ('#66a61e', '#e7298a', '#a6761d', '#666666')


def _plt():
    import matplotlib
    if 'matplotlib.pyplot' not in __import__('sys').modules:
        matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _colour(method: str, i: int) -> str:
    return METHOD_COLOURS.get(method, _FALLBACK[i % len(_FALLBACK)])


# ----------------------------------------------------------------------------- comparison


def comparison_chart(results: dict, path, *, table=None, title: str | None = None) -> Path:
    """Grouped, stacked bar chart of a comparison (``results.json`` document).

    Left: targets found per method and radius column, UAV->UGV (solid) under UGV only
    (hatched); the paper's totals, when ``table`` is given, as black ticks (scaled to our
    number of targets; for a variant, the figure of the method it varies).  Right: mean
    interception time after a UAV detection, with the paper's as black ticks.
    """
    from wisar_sim.paper import METHOD_LABELS
    plt = _plt()
    import numpy as np
    runs = results['runs']
    methods = list(dict.fromkeys(r['method'] for r in runs))
    cols = list(dict.fromkeys((r['uav_radius_m'], r['ugv_radius_m']) for r in runs))
    cell = {(r['method'], r['uav_radius_m'], r['ugv_radius_m']): r for r in runs}
    n = results['targets']
    scale = n / 1000.0
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={'width_ratios': [3, 2]})
    try:
        width = 0.8 / max(1, len(methods))
        x0 = np.arange(len(cols))
        paper_drawn = False
        for k, m in enumerate(methods):
            xs = x0 - 0.4 + width * (k + 0.5)
            a = np.array([cell[(m, *c)]['uav_then_ugv'] for c in cols], float)
            b = np.array([cell[(m, *c)]['ugv_only'] for c in cols], float)
            col = _colour(m, k)
            lab = METHOD_LABELS.get(m, m)
            ax.bar(xs, a, width * 0.92, color=col)
            ax.bar(xs, b, width * 0.92, bottom=a, color=col, alpha=0.45, hatch='//',
                   edgecolor='white')
            inter = [cell[(m, *c)]['mean_intercept_s'] for c in cols]
            ax2.bar(xs, [np.nan if v is None else v for v in inter], width * 0.92, color=col)
            if table is not None:
                for j, c in enumerate(cols):
                    from wisar_sim.tasks import method_base
                    pc = table.cell(method_base(m), *c)
                    if pc is None:
                        continue
                    ax.hlines(pc['total'] * scale, xs[j] - width * 0.46, xs[j] + width * 0.46,
                              colors='black', linewidth=2)
                    ax2.hlines(pc['mean_intercept_s'], xs[j] - width * 0.46,
                               xs[j] + width * 0.46, colors='black', linewidth=2)
                    paper_drawn = True
        labels = [f'{"-" if a is None else f"{a:g}"}-{"-" if b is None else f"{b:g}"}'
                  for a, b in cols]
        for axis in (ax, ax2):
            axis.set_xticks(x0, labels)
            axis.set_xlabel('r_UAV - r_UGV (m)')
            axis.grid(axis='y', alpha=0.3)
        ax.set_ylabel(f'targets found (of {n})')
        ax2.set_ylabel('mean interception time (s)')
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch
        handles = [Patch(color=_colour(m, k), label=METHOD_LABELS.get(m, m))
                   for k, m in enumerate(methods)]
        handles += [Patch(facecolor='#999999', label='UAV->UGV'),
                    Patch(facecolor='#999999', alpha=0.45, hatch='//', edgecolor='white',
                          label='UGV only')]
        if paper_drawn:
            handles.append(Line2D([], [], color='black', lw=2, label='paper'))
        fig.legend(handles=handles, loc='lower center', ncol=min(len(handles), 9), fontsize=8,
                   frameon=False)
        for axis in (ax, ax2):
            lo, hi = axis.get_ylim()
            axis.set_ylim(0, hi * 1.05)
        if title is None:
            title = f"{results['scenario']}: {n} targets, seed {results['seed']}"
            if table is not None:
                title += f' (black: paper {table.title})'
        fig.suptitle(title, fontsize=10)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        path = Path(path)
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path


# ----------------------------------------------------------------------------- sweep

_RADIUS_STYLES = ('-', '--', ':', '-.')


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def sweep_chart(rows: list[dict], settings: dict, path, *, targets: int,
                title: str | None = None) -> Path:
    """Targets found against each swept key (``sweep.json`` rows).

    One panel per key of ``settings`` (``{key: [values...]}``, in sweep order), with the
    key's values along x (numeric keys on a numeric axis, others as categories); a line per
    method (colour) and UGV radius (line style).  When several keys are swept, a point is
    the mean over the combinations that share that value of the key."""
    from wisar_sim.paper import METHOD_LABELS
    plt = _plt()
    import json

    import numpy as np
    keys = list(settings)
    methods = list(dict.fromkeys(r['method'] for r in rows))
    radii = list(dict.fromkeys(r['ugv_radius_m'] for r in rows))
    ncol = min(3, len(keys))
    nrow = -(-len(keys) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow + 0.6), squeeze=False)
    try:
        for n, key in enumerate(keys):
            ax = axes[n // ncol][n % ncol]
            values = list(settings[key])
            numeric = all(_is_number(v) for v in values)
            xs = np.array(values, float) if numeric else np.arange(len(values), dtype=float)
            order = np.argsort(xs, kind='stable')
            for k, m in enumerate(methods):
                for j, r in enumerate(radii):
                    ys = []
                    for v in values:
                        tot = [row['total'] for row in rows if row['method'] == m
                               and row['ugv_radius_m'] == r and row[key] == v]
                        ys.append(float(np.mean(tot)) if tot else np.nan)
                    ys = np.array(ys)
                    ax.plot(xs[order], ys[order], _RADIUS_STYLES[j % len(_RADIUS_STYLES)],
                            color=_colour(m, k), marker='o', markersize=4, linewidth=1.6)
            if not numeric:
                ax.set_xticks(xs, [v if isinstance(v, str) else json.dumps(v) for v in values])
            elif len(values) <= 12:
                ax.set_xticks(xs, [f'{v:g}' for v in values])
            others = [k2 for k2 in keys if k2 != key]
            ax.set_title(key + (f'\n(mean over {", ".join(others)})' if others else ''),
                         fontsize=9)
            ax.set_xlabel(key, fontsize=8)
            ax.set_ylabel(f'targets found (of {targets})', fontsize=8)
            ax.set_ylim(0, max(1.0, ax.get_ylim()[1] * 1.05))
            ax.grid(alpha=0.3)
        for n in range(len(keys), nrow * ncol):
            axes[n // ncol][n % ncol].set_visible(False)
        from matplotlib.lines import Line2D
        handles = [Line2D([], [], color=_colour(m, k), lw=2, label=METHOD_LABELS.get(m, m))
                   for k, m in enumerate(methods)]
        if len(radii) > 1:
            handles += [Line2D([], [], color='#555555', lw=1.6,
                               linestyle=_RADIUS_STYLES[j % len(_RADIUS_STYLES)],
                               label=f'r_UGV {"-" if r is None else f"{r:g}"} m')
                        for j, r in enumerate(radii)]
        fig.legend(handles=handles, loc='lower center', ncol=min(len(handles), 8), fontsize=8,
                   frameon=False)
        if title:
            fig.suptitle(title, fontsize=10)
        fig.tight_layout(rect=(0, 0.08 if nrow == 1 else 0.05, 1, 1))
        path = Path(path)
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path


# ----------------------------------------------------------------------------- missions

UAV_COLOUR = '#1a9641'
UGV_COLOUR = '#2c7bb6'
TRUE_COLOUR = '#d7191c'
FALSE_COLOUR = '#f781bf'


def _label(name: str) -> str:
    kind, _, idx = name.partition('_')
    return f'{kind.upper()}-{idx}'


def scene_view(ctx, history, margin: float = 1.1, min_half_m: float = 800.0):
    """A square view around the LKP holding the outermost curve searched and every vehicle
    and target of the mission: ``(xmin, xmax, ymin, ymax)``."""
    import numpy as np
    c = ctx.curves
    t_last = float(history['t'][-1])
    r = float(np.max(c.radius(c.bearings_rad, t_last, 100.0)))
    lkp = np.asarray(ctx.scenario.lkp, float)
    pts = np.concatenate([history['vehicles'].reshape(-1, 2), history['targets'].reshape(-1, 2)])
    r = max(r, float(np.max(np.abs(pts - lkp))) if pts.size else 0.0)
    half = max(min_half_m, margin * r)
    return (lkp[0] - half, lkp[0] + half, lkp[1] - half, lkp[1] + half)


class MissionScene:
    """The artists of one view of a recorded mission, updated by :meth:`update` (so that an
    animation redraws only what moves).

    ``history``: ``MissionResult.history`` (``t`` (K,), ``names`` (V,), ``vehicles`` (V, K, 2),
    ``modes``, ``targets`` (T, K, 2), ``n_true``); ``target_paths``: ``(times (n,),
    paths (T, n, 2))`` since the targets left the LKP; ``pcts``: ``{'ugv': [...],
    'uav_edges': [...]}`` percentiles of the curves to draw."""

    def __init__(self, ax, ctx, history, target_paths, *, pcts, view, tail_s=30.0,
                 labels=True, marker_scale=1.0, raster_px: int | None = None):
        import numpy as np
        from wisar_coordinator.viz import plot_terrain
        self.ax, self.ctx, self.h = ax, ctx, history
        self.tt, self.tp = target_paths
        self.tail_s = float(tail_s)
        self.pcts = pcts
        if raster_px:
            # An animation redraws every frame: draw the terrain once, as one image.
            ax.imshow(terrain_raster(ctx.terrain, view, raster_px), extent=view,
                      origin='upper', interpolation='nearest', zorder=0)
            ax.set_aspect('equal')
            ax.set_xlabel('x (m)')
            ax.set_ylabel('y (m)')
        else:
            plot_terrain(ax, ctx.terrain, extent_m=view)
        ax.set_xlim(view[0], view[1])
        ax.set_ylim(view[2], view[3])
        self._curve_lines = []
        th = np.linspace(0.0, 2.0 * np.pi, 361)
        self._th = th
        for p in pcts.get('ugv', []):
            (ln,) = ax.plot([], [], color='#404040', lw=0.9, zorder=3)
            self._curve_lines.append((p, ln))
        for p in pcts.get('uav_edges', []):
            (ln,) = ax.plot([], [], color='#1a9641', lw=0.8, ls='--', zorder=3, alpha=0.8)
            self._curve_lines.append((p, ln))
        lkp = ctx.scenario.lkp
        ax.plot([lkp[0]], [lkp[1]], marker='x', color='k', ms=6, zorder=4)
        n_true = int(history['n_true'])
        self._tgt = []
        for j in range(self.tp.shape[0]):
            col = TRUE_COLOUR if j < n_true else FALSE_COLOUR
            (ln,) = ax.plot([], [], color=col, lw=1.1, zorder=5)
            (pt,) = ax.plot([], [], marker='o' if j < n_true else 'X', color=col,
                            ms=6 * marker_scale, mec='k', mew=0.5, ls='none', zorder=8)
            self._tgt.append((ln, pt))
        self._veh = []
        for i, name in enumerate(history['names']):
            col = UAV_COLOUR if name.startswith('uav') else UGV_COLOUR
            (ln,) = ax.plot([], [], color=col, lw=1.6, zorder=6)
            (pt,) = ax.plot([], [], marker='o', color=col, ms=5 * marker_scale, mec='white',
                            mew=0.6, ls='none', zorder=7)
            txt = ax.text(0, 0, _label(name) if labels else '', fontsize=6, color=col,
                          zorder=9, clip_on=True)
            self._veh.append((ln, pt, txt))
        self.title = ax.set_title('', fontsize=9)

    def update(self, t: float, caption: str = ''):
        import numpy as np
        h = self.h
        ht = h['t']
        k = int(np.clip(np.searchsorted(ht, t + 1e-9) - 1, 0, ht.size - 1))
        k0 = int(np.searchsorted(ht, t - self.tail_s - 1e-9))
        curves = self.ctx.curves
        for p, ln in self._curve_lines:
            xy = curves.point(self._th, float(t), float(p))
            ln.set_data(xy[:, 0], xy[:, 1])
        n = int(np.searchsorted(self.tt, t + 1e-9))
        for j, (ln, pt) in enumerate(self._tgt):
            path = self.tp[j, :max(n, 1)]
            ln.set_data(path[:, 0], path[:, 1])
            pt.set_data([path[-1, 0]], [path[-1, 1]])
        x0, x1 = self.ax.get_xlim()
        off = 0.008 * (x1 - x0)
        for i, (ln, pt, txt) in enumerate(self._veh):
            tail = h['vehicles'][i, k0:k + 1]
            ln.set_data(tail[:, 0], tail[:, 1])
            x, y = h['vehicles'][i, k]
            pt.set_data([x], [y])
            txt.set_position((x + off, y + off))
            mode = h['modes'][i][k] if h.get('modes') else ''
            pt.set_markeredgecolor('k' if mode in ('track', 'virtual', 'intercept') else 'white')
        self.title.set_text(f't = {t:.0f} s' + (f': {caption}' if caption else ''))
        return [ln for _, ln in self._curve_lines] + [a for pair in self._tgt for a in pair] \
            + [a for tr in self._veh for a in tr] + [self.title]


def terrain_raster(terrain, view, px: int):
    """The terrain as ``wisar_coordinator.viz.plot_terrain`` draws it over ``view``, as an
    RGBA image of ``px`` x ``px`` pixels (first row at the top)."""
    import numpy as np
    from wisar_coordinator.viz import plot_terrain
    plt = _plt()
    fig = plt.figure(figsize=(px / 100.0, px / 100.0), dpi=100)
    try:
        ax = fig.add_axes((0, 0, 1, 1))
        plot_terrain(ax, terrain, extent_m=view)
        ax.set_xlim(view[0], view[1])
        ax.set_ylim(view[2], view[3])
        ax.set_aspect('auto')
        ax.axis('off')
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba()).copy()
    finally:
        plt.close(fig)
    return img


def _legend(ax):
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=TRUE_COLOUR, lw=1.2, label='true target'),
               Line2D([], [], color=FALSE_COLOUR, lw=1.2, label='false target'),
               Line2D([], [], color=UAV_COLOUR, lw=1.6, label='UAV (last 30 s)'),
               Line2D([], [], color=UGV_COLOUR, lw=1.6, label='UGV (last 30 s)'),
               Line2D([], [], color='#404040', lw=0.9, label='UGV curves'),
               Line2D([], [], color=UAV_COLOUR, lw=0.8, ls='--', label='UAV range edges')]
    ax.legend(handles=handles, fontsize=6, loc='lower left', framealpha=0.8)


def mission_snapshot(path, ctx, history, target_paths, t, *, pcts, caption='', centre=None,
                     tail_s=30.0, close_half_m=350.0) -> Path:
    """One snapshot of a recorded mission at time ``t`` (like the paper's Figs. 12-14): the
    whole search area and, when ``centre`` is given, a close-up around it."""
    plt = _plt()
    ncol = 2 if centre is not None else 1
    fig, axes = plt.subplots(1, ncol, figsize=(6.2 * ncol, 6.0), squeeze=False)
    try:
        view = scene_view(ctx, history)
        s = MissionScene(axes[0, 0], ctx, history, target_paths, pcts=pcts, view=view,
                         tail_s=tail_s, labels=False)
        s.update(t)
        s.title.set_text('')
        _legend(axes[0, 0])
        if centre is not None:
            cx, cy = centre
            r = close_half_m
            axes[0, 0].add_patch(_rect(cx - r, cy - r, 2 * r))
            z = MissionScene(axes[0, 1], ctx, history, target_paths, pcts=pcts,
                             view=(cx - r, cx + r, cy - r, cy + r), tail_s=tail_s,
                             marker_scale=1.4)
            z.update(t)
            z.title.set_text('close-up')
        fig.suptitle(f'{ctx.scenario.name}: t = {t:.0f} s' + (f' - {caption}' if caption else ''),
                     fontsize=10)
        fig.tight_layout()
        path = Path(path)
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path


def _rect(x, y, w):
    from matplotlib.patches import Rectangle
    return Rectangle((x, y), w, w, fill=False, ec='k', lw=0.8, zorder=10)


def mission_gif(path, ctx, history, target_paths, *, pcts, frame_times, tail_s=30.0,
                fps: int = 8, dpi: int = 72) -> Path:
    """The recorded mission as an animated GIF (matplotlib's Pillow writer), one frame per
    entry of ``frame_times`` (s)."""
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter
    fig, ax = plt.subplots(figsize=(6.0, 6.0))
    try:
        s = MissionScene(ax, ctx, history, target_paths, pcts=pcts,
                         view=scene_view(ctx, history), tail_s=tail_s, labels=True,
                         raster_px=480)
        _legend(ax)
        fig.tight_layout()
        anim = FuncAnimation(fig, lambda t: s.update(float(t)), frames=list(frame_times),
                             blit=False, repeat=False)
        path = Path(path)
        anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi)
    finally:
        plt.close(fig)
    return path
