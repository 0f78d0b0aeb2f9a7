"""The terrain-perception ablation figure and the critic figure, from result files.

Ablation figure (reference row = "ours", variants from the manifest's ``figures.ablation``):

- (a) L9 success (%) per terrain family and over all families, with Wilson 95 % intervals;
- (b) L9 success difference from the reference (percentage points) per (terrain family,
  motion group) for the families of ``PaperConfig.motion_group_families`` (non-flat families
  by default; 48 episodes per bar at the default scale with four motion groups);
- (c) success difference from the reference (pp) at every terrain level L0..L9, all families.

Differences are computed on matched episodes (same specs), so they need both rows evaluated.

Critic figure (``figures.critic``: split vs aggregate row): mean episode length (control
steps) and timeout rate (%) from each row's ``training_curves`` on one PPO-iteration axis
(stage 1 then stage 2, `pgmt.eval.training.global_iteration_axis`), drawn as causal EMAs
(:func:`causal_ema`, restarted at the start of each stage so stage-1 values do not leak into
stage 2) over the raw logs (faint), a dashed line at perception injection.

Glimpse-count figure: completion (all episodes) and L9 success against N_g, with Wilson 95 %
intervals, from the results of the glimpse-encoder rows (``ours``, ``2glimpse``) and their
variants that change only ``model.terrain.num_glimpses`` (a sweep's jobs,
``ours@model.terrain.num_glimpses=N.json``).

A row without a result (or without curves) is listed as "missing" in the legend, not drawn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from pgmt.eval.stats import wilson_interval  # noqa: E402
from pgmt.eval.training import global_iteration_axis  # noqa: E402
from pgmt.paper.config import PaperConfig  # noqa: E402
from pgmt.paper.manifest import Manifest  # noqa: E402

COLORS = ("#1b5e9e", "#d95f02", "#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#a6761d")


def causal_ema(x: Sequence[float | None], alpha: float, starts: Sequence[int] = ()) -> np.ndarray:
    """Exponential moving average ``e_i = alpha x_i + (1 - alpha) e_{i-1}``, ``e`` = first value.

    Causal: ``e_i`` depends only on ``x_0..x_i``. Missing values (``None``/NaN) keep the
    previous average (NaN before the first value). At each index in ``starts`` the average
    restarts from that value.
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha={alpha} must be in (0, 1]")
    vals = np.array([np.nan if v is None else float(v) for v in x], dtype=np.float64)
    out = np.full(vals.shape, np.nan)
    restart = set(int(s) for s in starts)
    e = np.nan
    for i, v in enumerate(vals):
        if i in restart:
            e = np.nan
        if np.isfinite(v):
            e = v if not np.isfinite(e) else alpha * v + (1.0 - alpha) * e
        out[i] = e
    return out


# --------------------------------------------------------------------------------------------
# data of the ablation figure
# --------------------------------------------------------------------------------------------
def _episodes(result: Mapping) -> dict[str, np.ndarray]:
    ep = result["episodes"]
    return {
        "index": np.asarray(ep["index"], dtype=np.int64),
        "family": np.asarray(ep["family"], dtype=object),
        "level": np.asarray(ep["level"], dtype=np.int64),
        "group": np.asarray(ep["motion_group"], dtype=object),
        "completed": np.asarray(ep["completed"], dtype=bool),
    }


def success_with_ci(completed: np.ndarray) -> tuple[float, float, float, int]:
    """``(rate, ci_low, ci_high, n)`` of a boolean array (NaNs when empty)."""
    n = int(completed.size)
    if n == 0:
        return np.nan, np.nan, np.nan, 0
    k = int(completed.sum())
    lo, hi = wilson_interval(k, n)
    return k / n, lo, hi, n


def l9_by_family(result: Mapping, level: int = 9) -> dict[str, tuple[float, float, float, int]]:
    """L9 success per family (protocol order) plus ``"all"``: ``(rate, lo, hi, n)``."""
    e = _episodes(result)
    at = e["level"] == level
    out = {
        f: success_with_ci(e["completed"][at & (e["family"] == f)])
        for f in result["protocol"]["families"]
    }
    out["all"] = success_with_ci(e["completed"][at])
    return out


def matched_difference(variant: Mapping, reference: Mapping, mask_fn) -> tuple[float, int]:
    """Success(variant) - success(reference) in percentage points over the matched episodes
    selected by ``mask_fn(episodes) -> bool [E]`` (applied to the reference's specs), and n."""
    ev, er = _episodes(variant), _episodes(reference)
    if (
        not np.array_equal(ev["index"], er["index"])
        or not np.array_equal(ev["family"], er["family"])
        or not np.array_equal(ev["level"], er["level"])
    ):
        raise ValueError(
            "variant and reference were evaluated on different episodes; rerun the "
            "protocol with the same seed and scale"
        )
    m = mask_fn(er)
    n = int(m.sum())
    if n == 0:
        return np.nan, 0
    return 100.0 * (ev["completed"][m].mean() - er["completed"][m].mean()), n


# --------------------------------------------------------------------------------------------
# drawing
# --------------------------------------------------------------------------------------------
def _label(manifest: Manifest, name: str, present: bool) -> str:
    display = manifest.row(name).display
    return display if present else f"{display} (missing)"


def _missing_note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def ablation_figure(
    manifest: Manifest, results: Mapping[str, dict], cfg: PaperConfig
) -> plt.Figure:
    """Panels (a), (b), (c) of the terrain-perception ablation figure."""
    spec = manifest.figures.get("ablation") or {}
    ref_name = spec.get("reference", "ours")
    names = [ref_name, *spec.get("variants", [])]
    evaluated = {n: results[n] for n in names if n in results and results[n]["kind"] == "evaluated"}
    colors = {n: COLORS[i % len(COLORS)] for i, n in enumerate(names)}
    lv = cfg.l9_level
    ref_display = manifest.row(ref_name).display

    fig = plt.figure(figsize=(12, 8.6), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0])
    ax_a = fig.add_subplot(grid[0, 0])
    ax_c = fig.add_subplot(grid[0, 1])
    ax_b = fig.add_subplot(grid[1, :])
    handles = [
        Patch(facecolor=colors[n], label=_label(manifest, n, True))
        if n in evaluated
        else Patch(
            facecolor="none", edgecolor=colors[n], hatch="///", label=_label(manifest, n, False)
        )
        for n in names
    ]
    fig.legend(handles=handles, loc="outside upper center", ncols=len(names), frameon=False)

    # (a) L9 success per family with Wilson intervals
    ax_a.set_title(f"(a) L{lv} success with Wilson 95% intervals", loc="left", fontsize=10)
    if evaluated:
        families = list(next(iter(evaluated.values()))["protocol"]["families"])
        cats = [*families, "all"]
        x = np.arange(len(cats))
        width = 0.8 / len(names)
        for j, n in enumerate(names):
            if n not in evaluated:
                continue
            stats = l9_by_family(evaluated[n], lv)
            rate, lo, hi = (np.array([stats[c][k] for c in cats]) * 100 for k in range(3))
            ax_a.bar(
                x + (j - (len(names) - 1) / 2) * width,
                rate,
                width,
                color=colors[n],
                yerr=np.stack([rate - lo, hi - rate]),
                capsize=1.5,
                error_kw={"lw": 0.7},
            )
        ax_a.set_xticks(x, [c if c != "all" else "all" for c in cats])
        ax_a.set_ylim(0, 105)
        ax_a.set_ylabel(f"L{lv} success (%)")
        n_cell = l9_by_family(next(iter(evaluated.values())), lv)[families[0]][3]
        ax_a.set_xlabel(f"terrain family ({n_cell} episodes per family)")
    else:
        _missing_note(ax_a, "no evaluated ablation row (missing)")

    ref = evaluated.get(ref_name)
    variants = names[1:]
    ax_b.set_title(
        f"(b) L{lv} motion-group success difference from {ref_display}",
        loc="left",
        fontsize=10,
        pad=16,
    )
    ax_c.set_title(f"(c) success difference from {ref_display}, L0-L9", loc="left", fontsize=10)
    if ref is None:
        for ax in (ax_b, ax_c):
            _missing_note(ax, f"{_label(manifest, ref_name, False)}: no differences to show")
        return fig
    for ax in (ax_b, ax_c):
        ax.axhline(0.0, color="0.3", lw=0.8)

    # (b) per (family, motion group) at L9, families of cfg.motion_group_families
    e_ref = _episodes(ref)
    at = e_ref["level"] == lv
    cells = [
        (f, g)
        for f in ref["protocol"]["families"]
        if f in cfg.motion_group_families
        for g in dict.fromkeys(e_ref["group"][at & (e_ref["family"] == f)].tolist())
    ]
    if not cells:
        _missing_note(ax_b, f"no L{lv} episodes of {', '.join(cfg.motion_group_families)}")
    counts = [int((at & (e_ref["family"] == f) & (e_ref["group"] == g)).sum()) for f, g in cells]
    xb = np.arange(len(cells))
    wb = 0.8 / max(1, len(variants))
    for j, n in enumerate(variants):
        if n not in evaluated:
            continue
        diffs = [
            matched_difference(
                evaluated[n],
                ref,
                lambda e, f=f, g=g: (e["level"] == lv) & (e["family"] == f) & (e["group"] == g),
            )[0]
            for f, g in cells
        ]
        ax_b.bar(xb + (j - (len(variants) - 1) / 2) * wb, diffs, wb, color=colors[n])
    ax_b.set_xticks(xb, [g for _, g in cells], rotation=30, ha="right", fontsize=8)
    fams = list(dict.fromkeys(f for f, _ in cells))
    for k, f in enumerate(fams):
        idx = [i for i, (ff, _) in enumerate(cells) if ff == f]
        ax_b.text(
            np.mean(idx),
            1.0,
            f,
            transform=ax_b.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=9,
            weight="bold",
        )
        if k:
            ax_b.axvline(idx[0] - 0.5, color="0.75", lw=0.8)
    per_bar = f"{counts[0]} episodes per bar" if len(set(counts)) == 1 else "episodes per bar vary"
    per_bar = per_bar if counts else "no bars"
    ax_b.set_xlabel(f"motion group within terrain family ({per_bar})")
    ax_b.set_ylabel("difference (pp)")

    # (c) per level over all families
    levels = list(ref["protocol"]["levels"])
    for n in variants:
        if n not in evaluated:
            continue
        diffs = [
            matched_difference(evaluated[n], ref, lambda e, L=L: e["level"] == L)[0] for L in levels
        ]
        ax_c.plot(levels, diffs, "o-", ms=4, color=colors[n])
    ax_c.set_xticks(levels, [f"L{L}" for L in levels])
    ax_c.set_xlabel("terrain level (all families)")
    ax_c.set_ylabel("difference (pp)")
    return fig


def critic_figure(manifest: Manifest, results: Mapping[str, dict], cfg: PaperConfig) -> plt.Figure:
    """Mean episode length and timeout rate over PPO iterations, split vs aggregate critic."""
    spec = manifest.figures.get("critic") or {}
    roles = [
        ("split", spec.get("split", "ours")),
        ("aggregate", spec.get("aggregate", "aggregate_critic")),
    ]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.9), layout="constrained")
    panels = [
        ("episode/length_mean", 1.0, "mean episode length (steps)"),
        ("episode/timeout_rate", 100.0, "timeout rate (%)"),
    ]
    drawn = False
    for j, (role, name) in enumerate(roles):
        color = COLORS[j]
        result = results.get(name)
        curves = (
            None
            if result is None or result["kind"] != "evaluated"
            else result.get("training_curves")
        )
        label = f"{role} critic: {_label(manifest, name, curves is not None)}"
        if curves is None:
            for ax in axes:
                ax.plot([], [], color=color, label=label)
            continue
        axis = np.asarray(global_iteration_axis(curves["iteration"], curves["stage"]))
        stage = list(curves["stage"])
        starts = [i for i in range(1, len(stage)) if stage[i] != stage[i - 1]]
        keep = np.ones(len(axis), bool) if cfg.max_iteration is None else axis <= cfg.max_iteration
        for ax, (key, scale, _) in zip(axes, panels, strict=True):
            raw = (
                np.array([np.nan if v is None else v for v in curves[key]], dtype=np.float64)
                * scale
            )
            ema = causal_ema(raw.tolist(), cfg.ema_alpha, starts)
            ax.plot(axis[keep], raw[keep], color=color, alpha=0.18, lw=0.7)
            ax.plot(axis[keep], ema[keep], color=color, lw=1.6, label=label)
            for s in starts:
                if keep[s]:
                    ax.axvline(axis[s], color=color, ls="--", lw=1.0)
        drawn = True
    for ax, (_, _, ylabel) in zip(axes, panels, strict=True):
        ax.set_xlabel("PPO iteration (stage 1, then stage 2)")
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0)
        if not drawn:
            _missing_note(ax, "no training curves (missing)")
    axes[1].set_ylim(0, 100)
    injection = _first_injection(results, [name for _, name in roles], cfg)
    if injection is not None:
        for ax in axes:
            ax.text(
                injection,
                1.0,
                "Tracking Pretraining  ",
                transform=ax.get_xaxis_transform(),
                ha="right",
                va="bottom",
                fontsize=8,
                color="0.3",
            )
            ax.text(
                injection,
                1.0,
                "  Perception Injection",
                transform=ax.get_xaxis_transform(),
                ha="left",
                va="bottom",
                fontsize=8,
                color="0.3",
            )
    axes[0].plot([], [], color="0.3", ls="--", lw=1.0, label="perception injection")
    fig.legend(
        *axes[0].get_legend_handles_labels(),
        loc="outside lower center",
        ncols=3,
        frameon=False,
        fontsize=9,
    )
    fig.suptitle(
        f"Split vs aggregate critic (causal EMA, alpha = {cfg.ema_alpha:g}; raw logs faint)",
        fontsize=10,
    )
    return fig


def _first_injection(
    results: Mapping[str, dict], names: Sequence[str], cfg: PaperConfig
) -> int | None:
    """Global iteration of the first stage change among the rows' curves (None if none)."""
    for name in names:
        result = results.get(name)
        curves = (
            None
            if result is None or result["kind"] != "evaluated"
            else result.get("training_curves")
        )
        if not curves:
            continue
        axis = global_iteration_axis(curves["iteration"], curves["stage"])
        stage = curves["stage"]
        for i in range(1, len(stage)):
            if stage[i] != stage[i - 1] and (
                cfg.max_iteration is None or axis[i] <= cfg.max_iteration
            ):
                return axis[i]
    return None


GLIMPSE_ROWS = ("ours", "2glimpse")
"""rows that use the glimpse encoder and differ only in N_g"""
_SWEPT_KEY = "model.terrain.num_glimpses"


def glimpse_count(result: Mapping) -> int | None:
    """N_g of the glimpse encoder a result's policy was trained with; None for another
    encoder or a config that does not say."""
    from pgmt.models.config import (
        GlimpseEncoderConfig,
        ZeroMapEncoderConfig,
        terrain_encoder_config,
    )

    terrain = ((result.get("config") or {}).get("model") or {}).get("terrain")
    if not isinstance(terrain, Mapping):
        return None
    if "encoder" in terrain:  # the one node of configs before 2026-12-22
        return int(terrain["num_glimpses"]) if terrain["encoder"] == "glimpse" else None
    try:
        enc = terrain_encoder_config(terrain)
    except ValueError:
        return None
    glimpse = isinstance(enc, GlimpseEncoderConfig) and not isinstance(enc, ZeroMapEncoderConfig)
    return enc.num_glimpses if glimpse else None


def glimpse_sweep(results: Mapping[str, dict], level: int = 9) -> list[dict]:
    """One point per N_g, in order: ``{"num_glimpses", "result", "overall", "l9"}`` (the two
    as `success_with_ci`), from the evaluated results of `GLIMPSE_ROWS` and of their variants
    that set only ``model.terrain.num_glimpses``. Where several results have one N_g, the row
    itself wins over a variant, then the first by file stem."""
    points: dict[int, dict] = {}
    for stem in sorted(results, key=lambda s: ("@" in s, s)):
        result = results[stem]
        variant = result.get("variant")
        swept = variant is None or (variant.startswith(_SWEPT_KEY + "=") and "," not in variant)
        if result["row"] not in GLIMPSE_ROWS or result["kind"] != "evaluated" or not swept:
            continue
        n = glimpse_count(result)
        if n is None or n in points:
            continue
        e = _episodes(result)
        points[n] = {
            "num_glimpses": n,
            "result": stem,
            "overall": success_with_ci(e["completed"]),
            "l9": success_with_ci(e["completed"][e["level"] == level]),
        }
    return [points[n] for n in sorted(points)]


def glimpse_figure(results: Mapping[str, dict], cfg: PaperConfig) -> plt.Figure:
    """Completion and L9 success (%) against the glimpse count N_g, Wilson 95 % intervals."""
    points = glimpse_sweep(results, cfg.l9_level)
    fig, ax = plt.subplots(figsize=(5.2, 3.6), layout="constrained")
    if not points:
        _missing_note(ax, "no glimpse-count results (ours, 2glimpse or a num_glimpses sweep)")
        return fig
    n = np.array([p["num_glimpses"] for p in points], dtype=float)
    for j, (key, label) in enumerate((("overall", "completion"), ("l9", f"L{cfg.l9_level}"))):
        rate, lo, hi = (100.0 * np.array([p[key][i] for p in points]) for i in range(3))
        ax.errorbar(n, rate, yerr=[rate - lo, hi - rate], fmt="o-", capsize=3,
                    color=COLORS[j], label=label)  # fmt: skip
    ax.set_xscale("log", base=2)
    ax.set_xticks(n, [str(int(v)) for v in n])
    ax.minorticks_off()
    ax.set_xlabel("terrain glimpses $N_g$")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False)
    return fig


def save(fig: plt.Figure, out_dir: Path, stem: str, dpi: int) -> list[Path]:
    """Write ``stem.png`` and ``stem.pdf``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    # no creation date: a rebuild from the same results gives the same committed files
    fig.savefig(paths[0], dpi=dpi)
    fig.savefig(paths[1], metadata={"CreationDate": None})
    plt.close(fig)
    return paths
