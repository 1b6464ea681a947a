"""Cut fidelity of the physics tracker: does the tracked body cut the notes its target cut?

For each source, track a 3p motion with the full-body humanoid exactly as the product does (the
shipped policy, online arm IK and balance feedback: ``robosaber track``'s and the physics agents'
defaults), score the target and the tracked motion on the same map under the ``game`` rules, and
compare them note by note (``robosaber.torchsaber.compare.compare_plays``). Sources:

* real replays with their maps (``<real>/metaguard-simsaber/*/replay.bsor`` + ``map/``; As It Was
  and King for a Day are held out from the shipped policy's training, Bang! and Naughty Little
  Demon were among its training chunks): the target is the recorded motion (the game rules with the
  replay's height, jump distance and modifiers; automatic height scored at its median for both);
* scripted plays (``--scripted MAP:DIFFICULTY:SEED:PRESET[:crouchS]``, maps from the same folder):
  the target is the playtest's kinematic agent (lookahead 1 s), tracked as its physics agent (hands
  x1); ``crouchS`` adds a 1 s crouch wall every S seconds (``robosaber.synthetic.augment``; none of
  the shared maps has one). With crouch walls (commit e2e6552,
  ``benchmarks/results/tracker_cuts_crouch_cpu.json``): Naughty Little Demon Expert+ every 8 s 3
  cuts lost, 3 resets; Bang! Expert+ every 10 s 17 lost, 8 resets; As It Was Hard every 10 s 18
  lost, 1 reset (the model card has the table and the diagnosis).

Printed per source: notes; good / bad / miss of the target and of the tracked motion; notes lost
(good -> bad or miss) and won (bad or miss -> good); the blade direction error (deg, all frames and
swing frames, where the target blade turns faster than 600 deg/s); the blade time offset (ms,
positive: the tracked blade lags); hand error (m), resets and falls of the tracking. Why it exists:
hands within 5 cm do not say that the sabers cut: a blade 10-20 degrees late in a swing misses.

CPU result (AMD EPYC, 2 cores, torch 2.13.0, C MuJoCo 4.0.1, commit 886d657 and again, the same to
the digit, at e2e6552 with the fourteenth session's fall rule and heading fade; the shipped policy of
the twelfth session with the thirteenth session's controller (shoulders kept off their gimbal line;
sabers reset from 1 m, a saber 0.5-1 m off counted as an excursion, ``excurs``; the heading
feedback); ``benchmarks/results/tracker_cuts_cpu.json``, 6 minutes; ``--scripted`` the six plays of
the table: ``as-it-was:Hard:{0,1,2}:intermediate``, ``bang:ExpertPlus:0:expert``,
``naughty-little-demon:ExpertPlus:0:expert``, ``king-for-a-day:ExpertPlus:0:expert``)::

    source                                  notes  target g/b/m  tracked g/b/m  lost won  blade deg  swing deg  offset ms  hands m  resets excurs
    as-it-was Normal (replay)                 241     241/0/0       239/2/0       2   0      4.2        9.1       -1.6    0.021       0      0
    bang Normal (replay)                      406     406/0/0       404/1/1       2   0      6.3       11.3       -2.1    0.032       0      0
    king-for-a-day ExpertPlus (replay)       1330    1316/5/9      1310/7/13     12   6     12.7       18.3       -6.5    0.045       0      0
    naughty-little-demon Easy (replay)         21      21/0/0        21/0/0       0   0      3.0       11.6       -2.3    0.016       0      0
    as-it-was Hard (intermediate seed 0)      494    475/0/19      470/0/24      7   2      7.3        8.8       -1.1    0.041       0      0
    as-it-was Hard (intermediate seed 1)      494    473/0/21      467/3/24      9   3      7.2        8.7       -0.9    0.039       0      1
    as-it-was Hard (intermediate seed 2)      494    476/0/18      474/1/19      3   1      7.2        8.3       -0.8    0.039       0      1
    bang ExpertPlus (expert seed 0)           735     728/0/7       723/6/6       8   3     12.3       13.6       -2.4    0.056       1      1
    naughty-little-demon ExpertPlus (expert)  135     134/0/1       132/1/2       2   0     12.9       18.8       -4.5    0.055       0      0
    king-for-a-day ExpertPlus (expert)       1330  1185/18/127   1158/20/152    41  14     14.2       17.8       -4.4    0.058       1      4

No fall anywhere; two resets in the ten plays (Bang! and King for a Day Expert+, a body stepping on
one foot). The tracked body keeps 98.6-100 % of the real replays' note outcomes (King for a Day
Expert+: 12 of 1316 good cuts lost, 6 mistakes turned good); on the intermediate player's As It Was
Hard it loses 3-9 cuts a seed. King for a Day Expert+ is beyond the scripted expert itself (127
misses, it fails by energy). The blade leads its target by 1-7 ms on average, so the cuts lost are
not a lag of the whole swing.

Usage (CPU, C MuJoCo; about 12 s per minute of song on one core)::

    python -m benchmarks.tracker_cuts [--real PATH] [--replays NAME,...] [--scripted as-it-was:Hard:0:intermediate]
        [--seconds S] [--json out.json]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".warp_cache"))

from benchmarks._common import ResultFile, machine_info  # noqa: E402  (after WARP_CACHE_PATH)
from robosaber.motion.types import Motion3p  # noqa: E402

POLICY = ROOT / "models" / "tracker" / "policy.pt"


def _cap(m: Motion3p, seconds: float | None) -> Motion3p:
    return m.first_seconds(seconds) if seconds else m


def _row(name: str, cmp, hands_m: float, resets: int, excursions: int, falls: int, seconds: float,
         wall_s: float) -> dict:
    d = cmp.to_dict()
    return {"source": name, "notes": len(cmp.outcomes_a), "target": d["counts_a"], "tracked": d["counts_b"],
            "lost": cmp.lost, "won": cmp.won, "flips": d["flips"], "flipped_notes": d["flipped_notes"],
            "blade_error_deg": d["blade_error_deg"], "blade_error_swing_deg": d["blade_error_fast_deg"],
            "blade_offset_ms": 1000.0 * d["blade_offset_s"], "mean_hand_error_m": hands_m,
            "resets": resets, "hand_excursions": excursions, "falls": falls, "seconds": seconds, "wall_s": wall_s}


def real_row(folder: Path, seconds: float | None) -> dict:
    """Track one SimSaber replay (folder with ``replay.bsor`` and ``map/``) and compare its cuts."""
    from robosaber.formats.maps import read_map
    from robosaber.formats.recording import read_recording
    from robosaber.motion.convert import recording_to_motion
    from robosaber.motion.normalize import from_body_frame, to_body_frame
    from robosaber.motion.resample import resample_motion
    from robosaber.torchsaber import TorchSaberConfig
    from robosaber.torchsaber.compare import compare_plays
    from robosaber.torchsaber.validate import config_for
    from robosaber.tracker.body import BodyParams
    from robosaber.tracker.track import track

    t0 = time.time()
    rec = read_recording(folder / "replay.bsor")
    diff = read_map(folder / "map").difficulty(rec.difficulty, rec.mode)
    target = _cap(recording_to_motion(rec, fps=60.0), seconds)
    body_m, centre, scale = to_body_frame(target)
    res = track(body_m, BodyParams(), policy=POLICY, arm_ik=True, balance=True)
    tracked = from_body_frame(resample_motion(res.motion[0], target.fps), centre, scale)
    cmp = compare_plays(target, tracked, diff, config_for(rec, TorchSaberConfig.game()))
    pe = res.pos_err[0]
    return _row(f"{folder.name} {rec.difficulty} (replay)", cmp, float(pe[:, 1:3].mean()), int(res.resets[0]),
                int(res.hand_excursions[0]), int(res.falls[0]), len(pe) / res.fps, time.time() - t0)


def scripted_row(real: Path, spec: str, seconds: float | None) -> dict:
    """Play ``MAP:DIFFICULTY:SEED:PRESET[:crouchS]`` with the playtest's kinematic agent, track it
    as the physics agent does and compare the cuts; ``crouchS`` adds a 1 s crouch wall every ``S``
    seconds to the map (:func:`robosaber.synthetic.augment.with_crouch_walls`)."""
    from robosaber.formats.maps import read_map
    from robosaber.population.agents import build_agents
    from robosaber.population.config import PopulationConfig
    from robosaber.population.units import kinematic_motion, track_motions
    from robosaber.torchsaber import TorchSaberConfig
    from robosaber.torchsaber.compare import compare_plays

    t0 = time.time()
    name, diff_name, seed, preset, *extra = spec.split(":")
    crouch = None
    for e in extra:
        if not e.startswith("crouch"):
            raise SystemExit(f"--scripted {spec}: unknown field {e!r} (known: crouchS)")
        crouch = float(e[len("crouch"):])
    cfg = PopulationConfig(scripted_preset=preset, lookaheads=[1.0], seeds=[int(seed)], physics_seeds=[int(seed)],
                           variants=["kinematic", "physics"])
    agents, _ = build_agents(cfg)
    kin = next(a for a in agents if not a.physics)
    phy = next(a for a in agents if a.physics and a.definition["hand_mass_scale"] == 1.0)
    diff = read_map(real / "metaguard-simsaber" / name / "map").difficulty(diff_name, "Standard")
    if crouch is not None:
        from robosaber.synthetic.augment import with_crouch_walls

        diff = with_crouch_walls(diff, crouch)
    target, height = kinematic_motion(kin.definition, diff, int(seed), "cpu")
    target = _cap(target, seconds)
    tracked = track_motions([phy.definition], [target], "cpu")[0]  # as the playtest's physics agent
    cmp = compare_plays(target, tracked.motion, diff, replace(TorchSaberConfig.game(), player_height=height))
    walls = f" +crouch {crouch:g}s" if crouch is not None else ""
    return _row(f"{name} {diff_name} ({preset} seed {seed}{walls})", cmp, tracked.mean_hand_error_m, tracked.resets,
                tracked.hand_excursions, tracked.falls, len(tracked.motion) / tracked.motion.fps, time.time() - t0)


def table(rows: list[dict]) -> str:
    head = (f"{'source':58s} {'notes':>5s} {'target g/b/m':>13s} {'tracked g/b/m':>13s} {'lost':>4s} {'won':>4s}"
            f" {'blade deg':>9s} {'swing deg':>9s} {'offset ms':>9s} {'hands m':>7s} {'resets':>6s} {'excurs':>6s} {'falls':>5s}")
    lines = [head]
    for r in rows:
        a, b = r["target"], r["tracked"]
        swing = "-" if r["blade_error_swing_deg"] is None else f"{r['blade_error_swing_deg']:.1f}"
        lines.append(f"{r['source']:58s} {r['notes']:5d} {a['good']:>5d}/{a['bad']}/{a['miss']:<5d} "
                     f"{b['good']:>5d}/{b['bad']}/{b['miss']:<5d} {r['lost']:4d} {r['won']:4d} "
                     f"{r['blade_error_deg']:9.1f} {swing:>9s} {r['blade_offset_ms']:9.1f} "
                     f"{r['mean_hand_error_m']:7.3f} {r['resets']:6d} {r['hand_excursions']:6d} {r['falls']:5d}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "data" / "real",
                    help="folder holding metaguard-simsaber/ (replays with maps)")
    ap.add_argument("--replays", default="all", help="comma-separated SimSaber folder names, 'all' or 'none'")
    ap.add_argument("--scripted", default="",
                    help="comma-separated MAP:DIFFICULTY:SEED:PRESET[:crouchS] plays (crouchS: a crouch wall every S s)")
    ap.add_argument("--seconds", type=float, default=None, help="only the first S seconds of each source")
    ap.add_argument("--json", type=Path, default=None, help="write the JSON result here (rewritten per row)")
    a = ap.parse_args(argv)
    from robosaber.run_support import torch_threads

    sim = a.real / "metaguard-simsaber"
    if not sim.is_dir():
        raise SystemExit(f"no replays with maps under {sim} (pass --real)")
    folders = sorted(p for p in sim.iterdir() if (p / "replay.bsor").is_file() and (p / "map").is_dir())
    if a.replays == "none":
        folders = []
    elif a.replays != "all":
        wanted = a.replays.split(",")
        missing = sorted(set(wanted) - {p.name for p in folders})
        if missing:
            raise SystemExit(f"no replay with a map named {', '.join(missing)} under {sim}")
        folders = [p for p in folders if p.name in wanted]
    args = vars(a) | {"real": os.path.relpath(a.real, ROOT), "json": os.path.relpath(a.json, ROOT) if a.json else None}
    out = ResultFile(a.json, "tracker_cuts", machine_info("cpu", "robosaber", "models", "benchmarks"), args)
    rows: list[dict] = []
    with torch_threads(1):
        for f in folders:
            rows.append(real_row(f, a.seconds))
            out.add(rows[-1])
            print(table(rows[-1:]).splitlines()[-1], flush=True)
        for spec in filter(None, a.scripted.split(",")):
            rows.append(scripted_row(a.real, spec, a.seconds))
            out.add(rows[-1])
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    m = out.data["machine"]
    print(f"\nmachine: {m['device']} ({m['cores']} cores), torch {m['versions']['torch']}, "
          f"mujoco {m['versions']['mujoco']}, commit {m['commit']}\n")
    print(table(rows))
    out.finish()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
