"""Figures that document the crosswalk simulator: speed profiles, population checks, braking cue.

``python -m pasmap.experiments.sim_figures --out docs/figures`` simulates the default study and
writes ``sim_speed_profiles.png``, ``sim_population_checks.png`` and ``sim_peak_deceleration.png``.
matplotlib (Agg) is imported only inside the plotting functions.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pasmap.sim import (
    SceneConfig,
    StudyConfig,
    peak_deceleration_mps2,
    simulate_study,
)
from pasmap.sim.world import disc_visible, driver_eye_xy
from pasmap.trajectory import Episode

__all__ = [
    "brake_reaction_time_s",
    "draw_peak_deceleration",
    "draw_speed_profiles",
    "histogram_bins",
    "main",
    "peak_deceleration_data",
    "plot_peak_deceleration",
    "plot_population_checks",
    "plot_speed_profiles",
    "speed_drop_at_crosswalk_mps",
    "speed_profile_data",
    "summarise_study",
]

BEHAVIOURS = ("none", "cross", "wait", "stand")
RESPONSES = ("yield", "slow", "speed_up", "ignore", "none")
#: Okabe-Ito colour-blind-safe qualitative palette (blue, orange, bluish green, reddish purple,
#: black, vermillion, sky blue): the first five, one per subject, are far apart in hue and lightness.
_SUBJECT_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#000000", "#D55E00", "#56B4E9")
#: The braking cue: a trial "brakes hard" when its peak 0.5 s mean deceleration exceeds this.
HARD_BRAKE_MPS2 = 1.0
#: Brake onset: the first deceleration beyond this after the pedestrian became visible [m/s^2].
BRAKE_ONSET_MPS2 = 0.8


def _accel(ep: Episode) -> np.ndarray:
    return np.diff(ep.observed.speed_mps) / np.diff(ep.time_s)


def _first_visible_step(ep: Episode, scene: SceneConfig) -> int | None:
    if not ep.pedestrians:
        return None
    ped = ep.pedestrians[0]
    eye = driver_eye_xy(
        ep.observed.xy_m[:, 0],
        ep.observed.xy_m[:, 1],
        ep.observed.heading_rad,
        scene.driver_eye_offset_m,
    )
    vis = disc_visible(eye, ped.xy_m, ped.width_m / 2, ep.static_obstacles) & ped.present
    return int(np.argmax(vis)) if vis.any() else None


def brake_reaction_time_s(ep: Episode, scene: SceneConfig | None = None) -> float | None:
    """Measured brake reaction time: first visibility of the pedestrian to brake onset [s].

    Brake onset is the first step at or after the first visibility from the driver's eye at which
    the car decelerates by more than ``BRAKE_ONSET_MPS2``; None without a pedestrian, a sighting or
    a brake onset, or when the car was already braking that hard at the first sighting. This is what a driving-simulator study would measure (it includes the pedal lag).
    """
    scene = scene or SceneConfig()
    k_vis = _first_visible_step(ep, scene)
    if k_vis is None:
        return None
    a = _accel(ep)
    if k_vis < a.size and a[k_vis] < -BRAKE_ONSET_MPS2:
        return None  # already braking (caution, distraction) when the pedestrian came into view
    braking = np.flatnonzero(a[k_vis:] < -BRAKE_ONSET_MPS2)
    if braking.size == 0:
        return None
    return float(ep.time_s[k_vis + braking[0]] - ep.time_s[k_vis])


def summarise_study(episodes: Sequence[Episode]) -> dict:
    """Numbers that describe a simulated study (frames, durations, responses per behaviour, ...).

    Returns
    -------
    dict
        JSON-serialisable summary.
    """
    durations = np.array([ep.time_s[-1] for ep in episodes])
    by_behaviour: dict[str, dict[str, float]] = {}
    for b in BEHAVIOURS:
        eps = [ep for ep in episodes if ep.labels.get("pedestrian") == b]
        counts = Counter(ep.labels["driver_response"] for ep in eps)
        by_behaviour[b] = {r: counts[r] / max(len(eps), 1) for r in RESPONSES if counts[r]}
        by_behaviour[b]["n_trials"] = len(eps)
    by_subject: dict[str, dict[str, float]] = {}
    for g in sorted({ep.group for ep in episodes}):
        eps = [ep for ep in episodes if ep.group == g and ep.labels["driver_response"] != "none"]
        counts = Counter(ep.labels["driver_response"] for ep in eps)
        by_subject[g] = {r: counts[r] / max(len(eps), 1) for r in RESPONSES if counts[r]}
    yields = [ep for ep in episodes if ep.labels["driver_response"] == "yield"]
    rts = [rt for ep in yields if (rt := brake_reaction_time_s(ep)) is not None]
    peak_decel = [float(-_accel(ep).min()) for ep in yields]
    min_speed = [float(ep.observed.speed_mps.min()) for ep in yields]
    peaks = np.array([peak_deceleration_mps2(ep.time_s, ep.observed.speed_mps) for ep in episodes])
    has_ped = np.array([ep.labels.get("pedestrian") != "none" for ep in episodes])
    no_ped = [ep for ep in episodes if ep.labels.get("pedestrian") == "none"]
    return {
        "n_trials": len(episodes),
        "frames": int(sum(ep.n_steps for ep in episodes)),
        "peak_decel_0p5s": {
            "threshold_mps2": HARD_BRAKE_MPS2,
            "share_above_without_pedestrian": float(np.mean(peaks[~has_ped] > HARD_BRAKE_MPS2))
            if (~has_ped).any()
            else None,
            "share_above_with_pedestrian": float(np.mean(peaks[has_ped] > HARD_BRAKE_MPS2)) if has_ped.any() else None,
        },
        "no_pedestrian": {
            "speed_drop_at_crosswalk_mps_mean": float(np.mean([speed_drop_at_crosswalk_mps(ep) for ep in no_ped]))
            if no_ped
            else None,
            "share_cautious": float(np.mean([ep.labels.get("driver_caution") == "yes" for ep in no_ped]))
            if no_ped
            else None,
            "share_distracted": float(
                np.mean([ep.labels.get("driver_distraction_s", "none") != "none" for ep in no_ped])
            )
            if no_ped
            else None,
        },
        "duration_s": {
            "mean": float(durations.mean()),
            "min": float(durations.min()),
            "max": float(durations.max()),
        },
        "response_fraction_by_behaviour": by_behaviour,
        "response_fraction_by_subject_when_seen": by_subject,
        "yield": {
            "n": len(yields),
            "brake_reaction_time_s_median": float(np.median(rts)) if rts else None,
            "brake_reaction_time_s_p10_p90": [
                float(np.percentile(rts, 10)),
                float(np.percentile(rts, 90)),
            ]
            if rts
            else None,
            "peak_decel_mps2_median": float(np.median(peak_decel)) if yields else None,
            "peak_decel_mps2_max": float(np.max(peak_decel)) if yields else None,
            "fraction_slowed_below_1_mps": float(np.mean(np.array(min_speed) < 1.0)) if yields else None,
            "fraction_full_stop": float(np.mean(np.array(min_speed) < 0.05)) if yields else None,
        },
    }


def speed_drop_at_crosswalk_mps(ep: Episode) -> float:
    """Initial speed minus the speed when the front bumper reaches the crosswalk's near edge (or at
    the end of the trial, if it ends before) [m/s]: the approach-speed reduction that before/after
    crosswalk studies report (Knoblauch et al.: about 1 mph, 0.45 m/s)."""
    cw = ep.crosswalk
    near = cw.center_xy_m[0] - cw.width_m / 2
    front = ep.observed.xy_m[:, 0] + ep.observed.length_m / 2
    k = min(int(np.searchsorted(front, near)), ep.n_steps - 1)
    return float(ep.observed.speed_mps[0] - ep.observed.speed_mps[k])


def _pyplot_and_folder(path: str | Path) -> tuple[Any, Path]:
    """matplotlib's pyplot (Agg, imported only when drawing) and ``path``, its folder made."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return plt, Path(path)


def speed_profile_data(episodes: Sequence[Episode], max_per_subject: int = 25) -> dict[str, Any]:
    """What :func:`draw_speed_profiles` draws: per pedestrian behaviour, the speed of at most
    ``max_per_subject`` trials per subject against the front bumper's distance to the crosswalk's
    near edge (concatenated, with offsets), their subjects, the crosswalk widths, response counts."""
    panels = []
    for behaviour in BEHAVIOURS:
        eps = [ep for ep in episodes if ep.labels.get("pedestrian") == behaviour]
        drawn: Counter[str] = Counter()
        xs, speeds, subjects = [], [], []
        for ep in eps:
            if drawn[ep.group] >= max_per_subject:
                continue
            drawn[ep.group] += 1
            near = ep.crosswalk.center_xy_m[0] - ep.crosswalk.width_m / 2
            xs.append(ep.observed.xy_m[:, 0] + ep.observed.length_m / 2 - near)  # front bumper - near edge
            speeds.append(ep.observed.speed_mps)
            subjects.append(int(ep.labels.get("subject", "0")))
        widths = [ep.crosswalk.width_m for ep in eps]
        counts = Counter(ep.labels["driver_response"] for ep in eps)
        panels.append(
            {
                "behaviour": behaviour,
                "n_trials": len(eps),
                "distance_m": np.concatenate(xs) if xs else np.zeros(0),
                "speed_mps": np.concatenate(speeds) if speeds else np.zeros(0),
                "offsets": np.cumsum([0, *(x.size for x in xs)]).astype(np.int64),
                "subject": np.array(subjects, dtype=np.int64),
                "crosswalk_width_m": [float(min(widths)), float(max(widths))] if eps else [],
                "response_counts": {r: int(counts[r]) for r in RESPONSES if counts[r]},
            }
        )
    subjects_all = sorted({int(ep.labels.get("subject", "0")) for ep in episodes})
    return {"panels": panels, "subjects": subjects_all, "max_per_subject": int(max_per_subject)}


def draw_speed_profiles(data: dict[str, Any], path: str | Path, note: str = "") -> Path:
    """Draw :func:`speed_profile_data`'s ``data`` into the PNG ``path`` (see :func:`plot_speed_profiles`)."""
    plt, path = _pyplot_and_folder(path)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True, sharey=True)
    for ax, panel in zip(axes.ravel(), data["panels"], strict=True):
        offsets = panel["offsets"]
        for i, k in enumerate(panel["subject"].tolist()):
            rows, colour = slice(int(offsets[i]), int(offsets[i + 1])), _SUBJECT_COLOURS[k % len(_SUBJECT_COLOURS)]
            ax.plot(panel["distance_m"][rows], panel["speed_mps"][rows], lw=0.6, alpha=0.55, color=colour)
        n = panel["n_trials"]
        if panel["crosswalk_width_m"]:
            narrow, wide = panel["crosswalk_width_m"]
            ax.axvspan(0.0, narrow, color="0.82", zorder=0)
            ax.axvspan(narrow, wide, color="0.92", zorder=0)
        counts = panel["response_counts"]
        text = ", ".join(f"{r} {counts[r] / max(n, 1):.0%}" for r in RESPONSES if counts.get(r))
        ax.set_title(f"pedestrian: {panel['behaviour']}  (n={n})\n{text}", fontsize=9)
        ax.axhspan(4.47, 6.71, color="tab:blue", alpha=0.06, zorder=0)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("front bumper - crosswalk near edge [m]")
    for ax in axes[:, 0]:
        ax.set_ylabel("speed [m/s]")
    handles = [
        plt.Line2D([], [], color=_SUBJECT_COLOURS[k % len(_SUBJECT_COLOURS)], label=f"subject {k}")
        for k in data["subjects"]
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(
        "Speed of the human-driven car by pedestrian behaviour\n(instructed 10-15 mph shaded blue; "
        "crosswalk band grey: narrowest band dark, up to the widest light)"
        + (f"\n{note}; at most {data['max_per_subject']} trials per subject and panel drawn" if note else ""),
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_speed_profiles(
    episodes: Sequence[Episode], path: str | Path, max_per_subject: int = 25, note: str = ""
) -> Path:
    """The observed car's speed against its distance to the crosswalk, per pedestrian behaviour.

    One panel per behaviour ("none", "cross", "wait", "stand"), one thin line per trial (at most
    ``max_per_subject`` per subject and panel), coloured by subject; the crosswalk band shaded.
    Writes and returns the PNG ``path`` (:func:`speed_profile_data`, :func:`draw_speed_profiles`).
    """
    return draw_speed_profiles(speed_profile_data(episodes, max_per_subject), path, note)


def histogram_bins(values: np.ndarray, n_bins: int = 30) -> np.ndarray:
    """Bin edges from 0 to the largest of ``values`` (at least 1.2 x the hard-braking cue, so the
    cue's line stays inside): a histogram's axis then ends where its own data ends."""
    top = max(float(np.max(values)) if np.size(values) else 0.0, 1.2 * HARD_BRAKE_MPS2)
    return np.linspace(0.0, top, n_bins + 1)


def peak_deceleration_data(episodes: Sequence[Episode]) -> dict[str, Any]:
    """What :func:`draw_peak_deceleration` draws: each trial's peak 0.5 s mean deceleration, whether
    it has a pedestrian, and the peaks of the trials without one by what made the driver slow."""
    peaks = np.array([peak_deceleration_mps2(ep.time_s, ep.observed.speed_mps) for ep in episodes])
    has_ped = np.array([ep.labels.get("pedestrian") != "none" for ep in episodes])
    groups: dict[str, list[float]] = {"neither": [], "caution": [], "distraction": [], "both": []}
    for ep, p in zip(episodes, peaks, strict=True):
        if ep.labels.get("pedestrian") != "none":
            continue
        caution = ep.labels.get("driver_caution") == "yes"
        distracted = ep.labels.get("driver_distraction_s", "none") != "none"
        key = "both" if caution and distracted else "caution" if caution else "distraction" if distracted else "neither"
        groups[key].append(p)
    by_cause = {k: np.asarray(v, dtype=float) for k, v in groups.items()}
    return {"peak_mps2": peaks, "has_pedestrian": has_ped, "no_pedestrian_by_cause": by_cause}


def draw_peak_deceleration(data: dict[str, Any], path: str | Path, note: str = "") -> Path:
    """Draw :func:`peak_deceleration_data`'s ``data`` into the PNG ``path`` (see :func:`plot_peak_deceleration`)."""
    plt, path = _pyplot_and_folder(path)
    peaks, has_ped = data["peak_mps2"], data["has_pedestrian"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9))
    ax = axes[0]
    for mask, label, colour in (
        (~has_ped, "no pedestrian", _SUBJECT_COLOURS[0]),
        (has_ped, "pedestrian", _SUBJECT_COLOURS[5]),
    ):
        if not mask.any():
            continue
        x = np.sort(peaks[mask])
        share = float(np.mean(x > HARD_BRAKE_MPS2))
        ax.step(
            x,
            np.arange(1, x.size + 1) / x.size,
            where="post",
            color=colour,
            label=f"{label} (n={x.size}): {share:.0%} above {HARD_BRAKE_MPS2:g}",
        )
    ax.axvline(HARD_BRAKE_MPS2, color="0.4", ls="--", lw=1)
    ax.set(
        xlabel="peak 0.5 s mean deceleration of the true track [m/s$^2$]",
        ylabel="share of trials at or below",
        title="braking is evidence, not proof",
        xlim=(0, None),
        ylim=(0, 1.01),
    )
    ax.legend(fontsize=8, loc="lower right")
    ax = axes[1]
    groups = data["no_pedestrian_by_cause"]
    bins = histogram_bins(np.concatenate([np.asarray(v, dtype=float) for v in groups.values()]))
    ax.hist(
        [groups[k] for k in groups],
        bins=bins,
        stacked=True,
        color=[_SUBJECT_COLOURS[i] for i in (4, 0, 1, 2)],
        alpha=0.85,
        label=[f"{k} ({len(v)})" for k, v in groups.items()],
    )
    ax.axvline(HARD_BRAKE_MPS2, color="0.4", ls="--", lw=1)
    ax.set(
        xlabel="peak 0.5 s mean deceleration [m/s$^2$]",
        ylabel="trials without a pedestrian",
        title="no pedestrian: what made the driver slow",
        xlim=(0.0, bins[-1] + (bins[1] - bins[0])),
    )
    ax.legend(fontsize=8, title="driver", title_fontsize=8)
    for a in axes:
        a.grid(alpha=0.3)
    fig.suptitle(
        "Peak braking of the human-driven car, trials with and without a pedestrian" + (f"\n{note}" if note else ""),
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_peak_deceleration(episodes: Sequence[Episode], path: str | Path, note: str = "") -> Path:
    """Per-trial peak of the 0.5 s mean deceleration, trials with vs without a pedestrian.

    Left: empirical CDFs of the peak for the two groups, with the share above 1 m/s^2 in the
    legend. Right: histogram of the peak in trials without a pedestrian, stacked by what made the
    driver slow (crosswalk caution, a distraction, both, neither). Writes and returns ``path``.
    """
    return draw_peak_deceleration(peak_deceleration_data(episodes), path, note)


def plot_population_checks(episodes: Sequence[Episode], path: str | Path, note: str = "") -> Path:
    """Simulated distributions beside the published ranges of ``docs/human_factors.md``.

    Panels: initial speed (instructed 4.5-6.7 m/s), peak deceleration of yielding trials
    (comfortable 3.4, firm 4-6, emergency 7-8 m/s^2), measured brake reaction time of yielding
    trials (0.7-0.75 expected, 1.25 unexpected, 1.5 s surprise), pedestrian walking speed (mean
    1.2-1.4, MUTCD 1.07, older 0.9-1.0, hurried 2-3 m/s), trial duration (paper: 5-10 s) and the
    yield rate per subject (Fitzpatrick et al. 2006: about 20 % to over 70 %).

    Parameters
    ----------
    episodes : sequence of Episode
    path : str or Path
        Output PNG.

    Returns
    -------
    Path
    """
    plt, path = _pyplot_and_folder(path)
    v0 = np.array([ep.observed.speed_mps[0] for ep in episodes])
    yields = [ep for ep in episodes if ep.labels["driver_response"] == "yield"]
    peak = np.array([-_accel(ep).min() for ep in yields])
    rts = np.array([rt for ep in yields if (rt := brake_reaction_time_s(ep)) is not None])
    ped_speed = np.array([ep.pedestrians[0].speed_mps.max() for ep in episodes if ep.pedestrians])
    dur = np.array([ep.time_s[-1] for ep in episodes])

    fig, axes = plt.subplots(2, 3, figsize=(11, 6.2))
    ax = axes[0, 0]
    ax.hist(v0, bins=30, color="tab:blue")
    ax.axvspan(4.47, 6.71, color="tab:green", alpha=0.15, label="instructed 10-15 mph")
    ax.set(title="initial speed v0", xlabel="m/s")
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    ax.hist(peak, bins=30, color="tab:blue")
    ax.axvline(3.4, color="tab:green", label="comfortable 3.4 (AASHTO)")
    ax.axvspan(4.0, 6.0, color="tab:orange", alpha=0.15, label="firm 4-6")
    ax.axvspan(7.0, 8.0, color="tab:red", alpha=0.15, label="emergency 7-8")
    ax.set(title=f"peak deceleration, yielding trials (n={len(yields)})", xlabel="m/s$^2$")
    ax.legend(fontsize=7)

    ax = axes[0, 2]
    ax.hist(rts, bins=30, color="tab:blue")
    ax.axvspan(0.7, 0.75, color="tab:green", alpha=0.4, label="expected 0.7-0.75 s")
    ax.axvline(1.25, color="tab:orange", label="unexpected 1.25 s")
    ax.axvline(1.5, color="tab:red", label="surprise 1.5 s (Green 2000)")
    ax.set(
        title=f"brake reaction time, yielding (n={rts.size})",
        xlabel="first visible -> decel > 0.8 m/s$^2$ [s]",
    )
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    ax.hist(ped_speed, bins=30, color="tab:blue")
    ax.axvspan(1.2, 1.4, color="tab:green", alpha=0.3, label="adult mean 1.2-1.4")
    ax.axvline(1.07, color="k", ls="--", label="MUTCD 1.07")
    ax.axvspan(0.9, 1.0, color="tab:purple", alpha=0.2, label="older 0.9-1.0")
    ax.axvspan(2.0, 3.0, color="tab:orange", alpha=0.15, label="hurried 2-3")
    ax.set(title=f"pedestrian walking speed (n={ped_speed.size})", xlabel="m/s")
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    ax.hist(dur, bins=30, color="tab:blue")
    ax.axvspan(5.0, 10.0, color="tab:green", alpha=0.15, label="paper: about 5-10 s")
    ax.set(
        title=f"trial duration (mean {dur.mean():.2f} s, {sum(ep.n_steps for ep in episodes):,} frames)",
        xlabel="s",
    )
    ax.legend(fontsize=7)

    ax = axes[1, 2]
    groups = sorted({ep.group for ep in episodes})
    rates = []
    for g in groups:
        seen = [ep for ep in episodes if ep.group == g and ep.labels["driver_response"] != "none"]
        rates.append(np.mean([ep.labels["driver_response"] == "yield" for ep in seen]) if seen else 0.0)
    ax.bar(
        range(len(groups)),
        rates,
        color=[_SUBJECT_COLOURS[i % len(_SUBJECT_COLOURS)] for i in range(len(groups))],
    )
    ax.axhspan(0.2, 0.7, color="tab:green", alpha=0.15, label="~20-70 % (Fitzpatrick 2006)", zorder=0)
    ax.set_xticks(range(len(groups)), [g.replace("subject_", "s") for g in groups])
    ax.set(
        title="yield rate when a pedestrian was seen",
        ylim=(0, 1),
        xlabel="subject",
        ylabel="share of trials that yield",
    )
    ax.legend(fontsize=7)
    for a in axes.ravel()[:5]:
        a.set_ylabel("trials")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    fig.suptitle("Simulated population vs published human-factors ranges" + (f" ({note})" if note else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Simulate the default study and write the three figures (and a JSON summary) to ``--out``."""
    parser = argparse.ArgumentParser(prog="python -m pasmap.experiments.sim_figures", description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-trials", type=int, default=1440)
    parser.add_argument("--summary", type=Path, default=None, help="also write the summary JSON here")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    episodes = simulate_study(StudyConfig(n_trials=args.n_trials), seed=args.seed)
    elapsed = time.perf_counter() - t0
    note = f"simulated study, seed {args.seed}: {args.n_trials} trials"
    profiles = plot_speed_profiles(episodes, args.out / "sim_speed_profiles.png", note=note)
    checks = plot_population_checks(episodes, args.out / "sim_population_checks.png", note=note)
    peaks = plot_peak_deceleration(episodes, args.out / "sim_peak_deceleration.png", note=note)
    summary = summarise_study(episodes)
    summary["simulate_study_s"] = elapsed
    text = json.dumps(summary, indent=2)
    if args.summary is not None:
        args.summary.write_text(text + "\n")
    sys.stdout.write(f"wrote {profiles}, {checks} and {peaks}\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
