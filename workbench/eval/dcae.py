"""`workbench eval dcae`: does the DCAE see the scene? Reconstructions and linear probes of its features.

For the crops of the given episode files, with a DCAE checkpoint:
- reconstruction PSNR (dB, pixels in [0, 1]) on the crops of episodes the DCAE was not trained on
  (its checkpoint lists the episodes it trained on), and on those it was;
- a linear probe from the features to the bowl's position on the table (m), fit on some bowl positions
  and tested on the others (grouped K-fold, `learners.probe`), against always guessing the mean;
- the same to the spoon tip's pixel in the crop (forward kinematics of the recorded joint angles through
  the camera calibration of the file's `env_args`), on the frames where the tip is inside the crop;
- the same to the scene's labels, barley high or low and bowl yellow or green, scored as how often the
  probe names the label on unseen positions (`scene_label_probes`);
- the reconstructions' PSNR over the spoon's pixels alone (`workbench.perception.spoon`: its boxes'
  silhouettes through the same kinematics and camera), which the whole crop's PSNR hardly sees;
- figures: a Fig.-7-style grid of originals against reconstructions at several bowl positions, and a
  second one of crops with the spoon in view (`reconstructions.png`), and the probes' predictions against the
  truth (`probe.png`).
Everything lands in `DIR/dcae_eval.json` (written last, atomically: a folder without it is unfinished).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.perception.spoon import episode_spoon_pixels

FIGURE_COLUMNS = 8


def psnr_db(mse: np.ndarray) -> float | None:
    """PSNR (dB) of the mean of per-image MSEs of [0, 1] images; None for no images."""
    return None if len(mse) == 0 else float(10 * np.log10(1.0 / max(float(np.mean(mse)), 1e-12)))


def _figure_picks(positions: np.ndarray, unseen: np.ndarray, count: int) -> np.ndarray:
    """Frames for the reconstruction figure: unseen crops first, spread over bowl positions and time."""
    pool = np.flatnonzero(unseen) if unseen.any() else np.arange(len(positions))
    names = list(dict.fromkeys(positions[pool]))
    step = max(1, len(names) // count)
    picks = []
    for name in names[::step][:count]:
        frames = pool[positions[pool] == name]
        picks.append(frames[len(picks) * 7 % len(frames)])  # a different phase of the scoop in each column
    return np.asarray(picks[:count], dtype=int)


def _spoon_figure_picks(positions: np.ndarray, seen: np.ndarray, spoon_pixels: np.ndarray, visible: np.ndarray,
                        count: int) -> np.ndarray:
    """Frames for the figure's spoon panel: crops with the spoon in view (``spoon_pixels`` of it at least
    `SPOON_IN_VIEW_PIXELS`, and the whole spoon unhidden by the arm: ``visible`` share 1), those not trained
    on where there are any, spread over bowl positions; none when the spoon is in view nowhere."""
    in_view = (spoon_pixels >= SPOON_IN_VIEW_PIXELS) & (visible >= SPOON_UNHIDDEN_SHARE)
    if not in_view.any():
        return np.zeros(0, dtype=int)
    pool = in_view & ~seen if (in_view & ~seen).any() else in_view
    return _figure_picks(positions, pool, count)


def evaluate_dcae_checkpoint(dcae_path: str | os.PathLike, data: Sequence[str | os.PathLike], out: Path,
                             folds: int = 4, tip_probe: bool = True) -> dict:
    """Measure a DCAE on episode files; write `out/dcae_eval.json` and its figures; return the JSON's content.

    Raises:
        UserError: a missing or unreadable checkpoint or file, crops of another modality or size than the
            DCAE's, or episodes at fewer than two bowl positions.
    """
    import torch

    from learners.checkpoint import load_dcae
    from learners.data import list_episodes, load_images
    from learners.figures import plot_reconstructions
    from learners.probe import linear_probe
    from learners.train import evaluate_dcae, reconstruct_crops
    from workbench.viz.probe import plot_probe

    loaded = load_dcae(dcae_path)
    infos = list_episodes(data)
    if not infos:
        raise UserError(f"no episodes in {', '.join(map(str, data))}; give episode files written by "
                        f"collect, teleop or plan-dataset")
    groups = {tuple(np.round(i.bowl_xy, 4)) for i in infos}
    if len(groups) < 2:
        raise UserError(f"the episodes are all at one bowl position {sorted(groups)[0]}; the probe needs at least "
                        f"two: add a planned set (workbench plan-dataset --grid 3 --out PLANNED.h5)")
    images = load_images(infos, loaded.config.modality, loaded.normaliser)
    side = images.images.shape[-1]
    if side != loaded.config.image_size:
        raise UserError(f"the crops are {side}x{side} but the DCAE {dcae_path} expects "
                        f"{loaded.config.image_size}x{loaded.config.image_size}; evaluate it on data from its camera")
    torch.set_num_threads(1)
    signals = evaluate_dcae(loaded.model, images.images)
    features, mse = signals["features"], signals["novelty"]

    trained = {_uid_key(u) for u in loaded.meta.get("provenance", {}).get("train_episodes", [])}
    episode_seen = np.array([_uid_key(i.uid) in trained for i in images.episodes])
    seen = episode_seen[images.episode]
    xy = np.array([images.episodes[k].bowl_xy for k in images.episode])
    positions = np.array([f"{images.episodes[k].bowl_xy[0]:.4f},{images.episodes[k].bowl_xy[1]:.4f}"
                          for k in images.episode])
    bowl = linear_probe(features, xy, positions, folds=folds)
    # A DCAE trained with the bowl-position objective saw its training positions' labels: the probe's fair
    # test is at positions the DCAE never trained on (and that no fold of the probe fitted).
    trained_xy = np.array((loaded.meta.get("provenance") or {}).get("bowl_xy", []), dtype=float).reshape(-1, 2)
    new_position = (np.ones(len(xy), bool) if not len(trained_xy) else
                    np.linalg.norm(xy[:, None, :] - trained_xy[None], axis=2).min(1) > POSITION_TOLERANCE_M)
    result = {
        "dcae": {"path": str(dcae_path), "fingerprint": loaded.fingerprint, "config": loaded.config.to_dict()},
        "data": {"files": [str(p) for p in data], "episodes": len(infos), "images": int(len(images)),
                 "bowl_positions": len(set(positions)), "images_not_trained_on": int((~seen).sum())},
        "psnr_db": {"not_trained_on": psnr_db(mse[~seen]), "trained_on": psnr_db(mse[seen]), "all": psnr_db(mse)},
        "features": {"dim": int(features.shape[1]), "dead": int((features.std(0) < 1e-3).sum()),
                     "std": [float(v) for v in features.std(0)]},
        "bowl_probe_cm": bowl.summary(100.0, "cm"),
        "bowl_probe_cm_positions_dcae_never_saw": bowl.subset(new_position).summary(100.0, "cm")
        if new_position.any() else None,
        "position_weight": float(((loaded.meta.get("training") or {}).get("config") or {}).get("position_weight", 0.0)),
        "scene_label_probes": _label_probes(features, images, positions, folds),
    }
    tip_probe_result = None
    if tip_probe:
        tips, spoon_masks, spoon_visible = episode_spoon_pixels(images.episodes, side)  # one kinematics pass
        inside = np.all((tips >= 0) & (tips < side), axis=1)
        if len(set(positions[inside])) >= 2:
            tip_probe_result = linear_probe(features[inside], tips[inside], positions[inside], folds=folds)
            result["spoon_tip_probe_px"] = {**tip_probe_result.summary(1.0, "px"),
                                            "frames_with_tip_in_crop": int(inside.sum())}
        else:
            result["spoon_tip_probe_px"] = None
            result["notes"] = ["the spoon tip is inside the crop at fewer than two bowl positions: no tip probe"]
        result["spoon_psnr_db"] = spoon_psnr(loaded.model, images.images, spoon_masks, seen, spoon_visible)

    out.mkdir(parents=True, exist_ok=True)
    picks = _figure_picks(positions, ~seen, FIGURE_COLUMNS)
    label = "not trained on" if (~seen[picks]).all() else "crops"
    panels = {label: reconstruct_crops(loaded.model, images.images[picks])}
    if tip_probe:
        # Fig. 7's bar is the bowl *and the spoon* in place: a second panel of crops in which the spoon is in view.
        spoon_picks = _spoon_figure_picks(positions, seen, spoon_masks.reshape(len(spoon_masks), -1).sum(1),
                                          spoon_visible, FIGURE_COLUMNS)
        if len(spoon_picks):
            # Short labels: a row label longer than the row's height runs into the next panel's.
            spoon_label = "spoon in view" if (~seen[spoon_picks]).all() else "spoon (trained)"
            panels[spoon_label] = reconstruct_crops(loaded.model, images.images[spoon_picks])
    figures = [plot_reconstructions(out / "reconstructions.png", panels,
                                    f"DCAE {Path(dcae_path).name}: originals above their reconstructions, "
                                    f"PSNR {result['psnr_db']['not_trained_on'] or result['psnr_db']['all']:.1f} dB"
                                    + ("\nspoon in view: crops in which the arm hides none of the spoon"
                                       if len(panels) > 1 else "")),
               plot_probe(out / "probe.png", xy, bowl.predictions, 100 * bowl.median_error,
                          None if tip_probe_result is None else (tips[inside], tip_probe_result.predictions),
                          None if tip_probe_result is None else tip_probe_result.median_error)]
    result["figures"] = [str(f) for f in figures]
    tmp = out / f"dcae_eval.json.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, out / "dcae_eval.json")
    return result


# The spoon counts as unhidden when the arm hides none of its sample points (`UR5Arm.spoon_visible_share`): the
# spoon panel's crops and the in-view spoon PSNR.
SPOON_UNHIDDEN_SHARE = 1.0

# The figure's spoon panel shows crops in which the spoon covers at least this many pixels (~1 % of a crop:
# the handle and cup well in view, not a tip at the edge).
SPOON_IN_VIEW_PIXELS = 150

# A crop counts for the spoon's PSNR when at least this many of its pixels are the spoon's (a spoon half out of
# the crop, or seen end on, is a handful of pixels whose error says little).
MIN_SPOON_PIXELS = 40


def spoon_psnr(model, images: np.ndarray, masks: np.ndarray, seen: np.ndarray, visible: np.ndarray | None = None,
               batch_size: int = 256) -> dict:
    """PSNR (dB) of the reconstructions over the spoon's pixels alone (``masks`` from `episode_spoon_masks`),
    on the crops not trained on and on those trained on: whether the DCAE draws the spoon where it is, which
    the whole crop's PSNR hardly sees (the spoon is ~1 % of a crop's pixels). With ``visible`` (the share of
    the spoon the camera sees past the arm, `episode_spoon_pixels`), the same again over the crops in which
    nothing hides it (``in_view``): the masks ignore occlusion, so the first figures also score the wrist
    drawn over a spoon that hangs under it."""
    import torch

    error, count = np.zeros(len(images)), masks.reshape(len(masks), -1).sum(1).astype(float)
    with torch.inference_mode():
        for start in range(0, len(images), batch_size):
            x = torch.from_numpy(images[start:start + batch_size]).float() / 255.0
            per_pixel = (model(x)[0].float().clamp(0, 1) - x).pow(2).mean(1, keepdim=True).numpy()
            error[start:start + len(x)] = (per_pixel * masks[start:start + len(x)]).reshape(len(x), -1).sum(1)
    counted = count >= MIN_SPOON_PIXELS

    def over(pick: np.ndarray) -> float | None:
        pick = pick & counted
        return None if not pick.any() else float(10 * np.log10(count[pick].sum() / max(error[pick].sum(), 1e-12)))

    result = {"not_trained_on": over(~seen), "trained_on": over(seen), "crops_counted": int(counted.sum()),
              "min_spoon_pixels": MIN_SPOON_PIXELS}
    if visible is not None:
        unhidden = visible >= SPOON_UNHIDDEN_SHARE
        result["in_view"] = {"not_trained_on": over(~seen & unhidden), "trained_on": over(seen & unhidden),
                             "crops_counted": int((counted & unhidden).sum())}
    return result


# Bowl positions closer than this are one position (plan-dataset's grid cells are >= 1 cm apart).
POSITION_TOLERANCE_M = 1e-3
SCENE_LABELS = (("barley_high", "volume", "high"), ("bowl_yellow", "bowl", "yellow"))  # (name, attribute, 1)


def _label_probes(features: np.ndarray, images, positions: np.ndarray, folds: int) -> dict:
    """Linear probes of the scene's labels (barley high or low, bowl yellow or green) on unseen positions: the
    LSTM can only act on a difference its features carry (a scoop deep enough for low barley). None for a
    label that does not vary in the data."""
    from learners.probe import linear_probe

    out = {}
    for name, attribute, one in SCENE_LABELS:
        labels = np.array([getattr(images.episodes[k], attribute) == one for k in images.episode], dtype=float)
        out[name] = (linear_probe(features, labels, positions, folds=folds).label_summary(labels)
                     if 0 < labels.mean() < 1 else None)
    return out


def _uid_key(uid: str) -> str:
    """``file:demo_N`` with the file resolved, so relative and absolute paths of one file compare equal."""
    file, _, name = uid.rpartition(":")
    return f"{Path(file).resolve()}:{name}"


def format_result(result: dict) -> str:
    """A few lines for the terminal."""
    p, b = result["psnr_db"], result["bowl_probe_cm"]
    lines = [f"{result['data']['images']} crops at {result['data']['bowl_positions']} bowl positions "
             f"({result['data']['images_not_trained_on']} from episodes the DCAE did not train on)",
             "PSNR: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f} dB" for k, v in p.items() if v is not None),
             f"dead features: {result['features']['dead']}/{result['features']['dim']}",
             f"bowl position probe on unseen positions: median {b['median']:.2f} cm over positions (p90 "
             f"{b['p90']:.2f}; always guessing the mean: {b['baseline_median']:.2f} cm)"]
    never = result.get("bowl_probe_cm_positions_dcae_never_saw")
    if never:
        lines.append(f"  at the {never['groups']} positions the DCAE never trained on: median {never['median']:.2f} cm "
                     f"(mean guess {never['baseline_median']:.2f} cm)")
    elif result.get("position_weight"):
        lines.append("  (the DCAE trained with the bowl-position objective at every position here: add a planned set "
                     "at other positions, e.g. workbench plan-dataset --grid 4 --seed 1, for a fair probe)")
    for name, probe in (result.get("scene_label_probes") or {}).items():
        if probe:
            lines.append(f"{name.replace('_', ' ')} probe on unseen positions: {100 * probe['accuracy']:.0f} % right "
                         f"(the majority label: {100 * probe['baseline_accuracy']:.0f} %)")
    spoon = result.get("spoon_psnr_db")
    if spoon and spoon["crops_counted"]:
        lines.append("spoon PSNR (its pixels alone): " + ", ".join(
            f"{k.replace('_', ' ')} {spoon[k]:.1f} dB" for k in ("not_trained_on", "trained_on")
            if spoon[k] is not None))
        in_view = spoon.get("in_view") or {}
        if in_view.get("crops_counted"):
            lines.append(f"  over the {in_view['crops_counted']} crops with the spoon unhidden by the arm: "
                         + ", ".join(f"{k.replace('_', ' ')} {in_view[k]:.1f} dB"
                                     for k in ("not_trained_on", "trained_on") if in_view[k] is not None))
    tip = result.get("spoon_tip_probe_px")
    if tip:
        lines.append(f"spoon tip probe: median {tip['median']:.1f} px (mean guess {tip['baseline_median']:.1f} px, "
                     f"{tip['frames_with_tip_in_crop']} frames with the tip in the crop)")
    return "\n".join(lines)
