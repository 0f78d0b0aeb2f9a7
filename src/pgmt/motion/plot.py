"""A one-page picture of a processed clip (matplotlib, Agg backend): joint angles, root height
and speed, foot contacts, the top view of pelvis and feet, and side-view stick figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pgmt.motion.process import ProcessedClip


def _parents(body_names: tuple[str, ...]) -> list[int]:
    """Parent index (into ``body_names``) of each body, -1 for the root (from the G1 model)."""
    from pgmt.motion.process import g1_info

    info = g1_info()
    model = info.model
    ids = list(info.body_ids)
    out = []
    for name in body_names:
        b = ids[info.body_names.index(name)]
        p = int(model.body_parentid[b])
        out.append(ids.index(p) if p in ids else -1)
    return out


def plot_clip(clip: ProcessedClip, out: str | Path, num_figures: int = 8) -> Path:
    """Draw ``clip`` into the PNG file ``out`` and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    t = np.arange(clip.num_frames) / clip.fps
    fig, axes = plt.subplots(3, 2, figsize=(15, 11), constrained_layout=True)
    fig.suptitle(f"{clip.name}  [{clip.tag}]  {clip.num_frames} frames, {clip.duration_s:.2f} s @ {clip.fps:g} Hz"
                 + (f"  ({len(clip.warnings)} warnings)" if clip.warnings else ""))  # fmt: skip
    legs = [
        i for i, n in enumerate(clip.joint_names) if any(k in n for k in ("hip", "knee", "ankle"))
    ]
    upper = [i for i in range(len(clip.joint_names)) if i not in legs]
    for ax, ids, title in (
        (axes[0, 0], legs, "leg joints (rad)"),
        (axes[0, 1], upper, "waist and arm joints (rad)"),
    ):
        for i in ids:
            ax.plot(t, clip.joint_pos[:, i], lw=1, label=clip.joint_names[i].removesuffix("_joint"))
        ax.set_title(title)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=6, ncol=3, loc="upper right")
    ax = axes[1, 0]
    ax.plot(t, clip.body_pos_w[:, 0, 2], "k", label="pelvis height (m)")
    ax.set_ylabel("pelvis height (m)")
    ax.set_xlabel("time (s)")
    ax2 = ax.twinx()
    ax2.plot(
        t, np.linalg.norm(clip.body_lin_vel_w[:, 0, :2], axis=1), "tab:blue", label="planar speed"
    )
    ax2.set_ylabel("pelvis planar speed (m/s)", color="tab:blue")
    ax.set_title("root height and speed")
    ax = axes[1, 1]
    feet = [clip.body_names.index(n) for n in ("left_ankle_roll_link", "right_ankle_roll_link")]
    for k, (name, color) in enumerate((("left", "tab:green"), ("right", "tab:red"))):
        z = clip.body_pos_w[:, feet[k], 2]
        ax.plot(t, z, color=color, lw=1, label=f"{name} ankle height (m)")
        ax.fill_between(
            t,
            -0.02 - 0.02 * k,
            -0.01 - 0.02 * k,
            where=clip.contacts[:, k],
            color=color,
            step="mid",
        )
    ax.set_title("foot heights; bars = reference contact (left upper, right lower)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8)
    ax = axes[2, 0]
    ax.plot(clip.body_pos_w[:, 0, 0], clip.body_pos_w[:, 0, 1], "k", lw=1, label="pelvis")
    for k, color in enumerate(("tab:green", "tab:red")):
        p = clip.body_pos_w[:, feet[k]]
        ax.plot(p[:, 0], p[:, 1], color=color, lw=0.6)
        c = clip.contacts[:, k]
        ax.plot(p[c, 0], p[c, 1], ".", color=color, ms=3)
    ax.set_aspect("equal", "datalim")
    ax.set_title("top view: pelvis and ankles (dots = in contact)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax = axes[2, 1]
    parents = _parents(clip.body_names)
    frames = np.linspace(0, clip.num_frames - 1, num_figures).astype(int)
    spacing = 0.8
    lift = 1.8  # the front view is drawn above the side view
    for j, f in enumerate(frames):
        p = clip.body_pos_w[f]
        # pelvis heading frame: side view (forward, up) below, front view (left, up) above
        q = clip.body_quat_w[f, 0]
        yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
        rel = p - p[0]
        fwd = np.cos(yaw) * rel[:, 0] + np.sin(yaw) * rel[:, 1]
        left = -np.sin(yaw) * rel[:, 0] + np.cos(yaw) * rel[:, 1]
        for h, z0 in ((fwd, 0.0), (left, lift)):  # front view: as seen from ahead of the robot
            x = h + j * spacing
            for b, pb in enumerate(parents):
                if pb >= 0:
                    is_left = "left" in clip.body_names[b]
                    color = "tab:green" if is_left else "tab:gray"
                    ax.plot([x[pb], x[b]], [p[pb, 2] + z0, p[b, 2] + z0], color=color, lw=1.5)
        ax.text(j * spacing, -0.08, f"{t[f]:.1f}s", ha="center", fontsize=7)
    ax.axhline(0, color="k", lw=0.5)
    ax.axhline(lift, color="k", lw=0.5)
    ax.set_aspect("equal")
    ax.set_title("stick figures (green = left): side view below, front view above")
    ax.set_ylim(-0.15, lift + 1.5)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
