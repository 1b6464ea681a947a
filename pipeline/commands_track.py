"""``robosaber track RECORDING``: follow a recording's 3p motion with the physics body.

The recording is a ``.bsor`` / ``.xror`` file or a recording id in the lake (its motion is read from
``replay_motion``). The policy defaults to the shipped one (``models/tracker/policy.pt``) and falls
back to the IK baseline (PD tracking of the retargeted pose) when none is shipped, which the output
says. Errors are reported at the control rate against the input resampled to it.

The player's motion is scaled so the median head height is the body's (1.5044 m) and recentred
(``robosaber.motion.normalize.to_body_frame``, the paper's height normalisation): the errors are in
the body's metres, and ``scale`` in the output says by how much the player was scaled. ``--out``
writes the physical motion mapped back into the recording's own frame and size. ``--map DIR`` (the
recording's map folder) also scores the recorded and the tracked motion on the recording's
difficulty under the game rules and reports the cuts the body kept (``cuts_*``, the blade's mean
direction error and time offset: :mod:`robosaber.torchsaber.compare`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from pipeline.cli import _config, _lake, app, console, out
from pipeline.richtext import esc

DEFAULT_POLICY = Path(__file__).resolve().parents[1] / "models" / "tracker" / "policy.pt"


def _motion_from_lake(recording_id: str):
    from pipeline.motion_reader import read_motions

    lake = _lake(_config(None, []))
    motions, skipped = read_motions(lake, [recording_id])
    if recording_id not in motions:
        why = skipped.get(recording_id, "not found")
        console.print(f"[red]error:[/red] recording {esc(repr(recording_id))} in the lake {esc(lake.uri)}: {esc(why)} (and no such file)")
        raise typer.Exit(2)
    return motions[recording_id]


def _map_difficulty(map_path: Path, rec, recording: str):
    """The recording's difficulty of the map folder ``map_path``; exits with a clear error when the
    recording is not a file (a lake id carries no difficulty) or the map lacks that difficulty."""
    from robosaber.errors import InputError
    from robosaber.formats.maps import read_map

    if rec is None:
        console.print(f"[red]error:[/red] --map needs a recording file (.bsor/.xror), not the lake id {esc(repr(recording))}")
        raise typer.Exit(2)
    try:
        return read_map(map_path).difficulty(rec.difficulty, rec.mode)
    except (InputError, KeyError, ValueError) as exc:
        console.print(f"[red]error:[/red] --map {esc(map_path)}: {esc(exc)}")
        raise typer.Exit(2) from None


def _cuts(rec, difficulty, recorded, tracked) -> dict:
    """The recorded and the tracked motion scored on the map (game rules, the recording's height,
    jump distance and modifiers) and compared note by note (robosaber.torchsaber.compare)."""
    from robosaber.torchsaber import TorchSaberConfig
    from robosaber.torchsaber.compare import compare_plays
    from robosaber.torchsaber.validate import config_for

    c = compare_plays(recorded, tracked, difficulty, config_for(rec, TorchSaberConfig.game()))
    return {"cuts_notes": len(c.outcomes_a), "cuts_recorded": c.counts_a, "cuts_tracked": c.counts_b,
            "cuts_kept_fraction": c.kept_fraction, "cuts_lost": c.lost, "cuts_won": c.won,
            "cuts_flips": c.flips, "mean_blade_error_deg": c.blade_error_deg,
            "blade_offset_ms": 1000.0 * c.blade_offset_s}


@app.command()
def track(
    recording: str = typer.Argument(..., help=".bsor/.xror file, or a recording id in the lake"),
    model: Optional[Path] = typer.Option(None, "--model", help="tracking policy (.pt); default: the shipped one"),
    hand_mass_scale: float = typer.Option(1.0, "--hand-mass-scale", help="hand mass multiplier (paper: 20)"),
    device: str = typer.Option("cpu", "--device", help="cpu (C MuJoCo) or cuda (MuJoCo Warp)"),
    seconds: Optional[float] = typer.Option(None, "--seconds", help="track only the first S seconds"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    out_file: Optional[Path] = typer.Option(None, "--out", help="write the physical 3p motion as XROR"),
    video: Optional[Path] = typer.Option(None, "--video", help="write a short rendered clip of the body (.mp4 or .gif)"),
    video_seconds: float = typer.Option(6.0, "--video-seconds", help="length of the --video clip (s)"),
    arm_ik: bool = typer.Option(True, "--arm-ik/--no-arm-ik", help="re-solve the arms' PD targets on the simulated body each step (closer hands; see the tracker's model card)"),
    balance: bool = typer.Option(True, "--balance/--no-balance", help="ankle and hip feedback on the centre of mass (fewer falls; see the tracker's model card)"),
    map_path: Optional[Path] = typer.Option(None, "--map", help="the recording's map folder: also score the recorded and the tracked motion on it (game rules) and report the cuts the body kept"),
) -> None:
    """Track a recording with the full-body physics humanoid; report errors, falls and resets."""
    from robosaber.errors import InputError
    from robosaber.formats.recording import read_recording
    from robosaber.motion.convert import recording_to_motion
    from robosaber.motion.normalize import from_body_frame, to_body_frame
    from robosaber.motion.resample import resample_motion
    from robosaber.tracker.backends import backend_for
    from robosaber.tracker.body import BodyParams
    from robosaber.tracker.track import track as run_track

    path = Path(recording)
    rec = None
    if path.exists():
        try:
            rec = read_recording(path)
        except InputError as exc:
            console.print(f"[red]error:[/red] {esc(exc)}")
            raise typer.Exit(2) from None
        motion = recording_to_motion(rec, fps=60.0)
    else:
        motion = _motion_from_lake(recording)
    if seconds is not None:
        motion = motion.first_seconds(seconds)
    difficulty = _map_difficulty(map_path, rec, recording) if map_path is not None else None
    recorded = motion
    motion, centre, scale = to_body_frame(motion)
    policy = model or (DEFAULT_POLICY if DEFAULT_POLICY.exists() else None)
    backend = backend_for(device)
    try:  # a --model file that is not weights only is refused here, before any tracking
        res = run_track(motion, BodyParams(hand_mass_scale=hand_mass_scale), policy=policy, backend=backend, device=device,
                        arm_ik=arm_ik, balance=balance)
    except InputError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    pe = res.pos_err[0]
    hands = pe[:, 1:3].reshape(-1)

    def times_s(frames) -> list[float]:  # control frames -> seconds from the motion's start
        return [round(float(k) / res.fps, 3) for k in frames]

    minutes = len(pe) / res.fps / 60.0
    result = {
        "recording": recording,
        "policy": str(policy) if policy else "ik_baseline",
        "arm_ik": arm_ik,
        "balance": balance,
        "hand_mass_scale": hand_mass_scale,
        "backend": backend,
        "seconds": len(pe) / res.fps,
        "scale": float(scale),
        "mean_hand_error_m": float(hands.mean()),
        "p95_hand_error_m": float(np.percentile(hands, 95)),
        "mean_head_error_m": float(pe[:, 0].mean()),
        "p95_head_error_m": float(np.percentile(pe[:, 0], 95)),
        "mean_rot_error_rad": float(res.rot_err[0].mean()),
        "falls": int(res.falls[0]),
        "resets": int(res.resets[0]),
        "falls_per_min": float(res.falls[0] / minutes) if minutes > 0 else 0.0,
        "resets_per_min": float(res.resets[0] / minutes) if minutes > 0 else 0.0,
        # when: where to look in the replay
        "reset_times_s": times_s(res.reset_frames[0]),
        "fall_times_s": times_s(res.fall_frames[0] if res.fall_frames else []),
        # a saber more than the head's reset distance off, left to the physics (see robosaber.tracker.track)
        "hand_excursions": int(res.hand_excursions[0]),
        "hand_excursion_times_s": times_s(res.excursion_frames[0]),
        # numerical failures of the physics (MuJoCo's bad-acceleration warnings): 0 in a healthy run
        "sim_unstable": int(res.unstable[0]) if res.unstable is not None else 0,
    }
    if difficulty is not None:
        result.update(_cuts(rec, difficulty, recorded, from_body_frame(resample_motion(res.motion[0], recorded.fps), centre, scale)))
    if out_file is not None:
        from robosaber.formats.xror import write_xror
        from robosaber.motion.convert import motion_to_recording

        out_file.write_bytes(write_xror(motion_to_recording(from_body_frame(res.motion[0], centre, scale),
                                                               recording_id=out_file.stem)))
        result["out"] = str(out_file)
    if video is not None:
        from robosaber.tracker.render import render_clip

        try:
            render_clip(res.qpos[0], res.fps, video, body=BodyParams(hand_mass_scale=hand_mass_scale),
                        t0=res.motion[0].t0, seconds=video_seconds)
        except (InputError, RuntimeError) as exc:
            console.print(f"[red]error:[/red] --video {esc(video)}: {esc(exc)}")
            raise typer.Exit(2) from None
        result["video"] = str(video)
    if as_json:
        print(json.dumps(result))
        return
    from rich.table import Table

    t = Table(title=esc(f"tracking {recording}"))
    t.add_column("quantity")
    t.add_column("value")
    for k, v in result.items():
        if isinstance(v, list):
            v = ", ".join(f"{x:.2f}" for x in v) or "none"
        t.add_row(k, f"{v:.4f}" if isinstance(v, float) else esc(v))
    out.print(t)
