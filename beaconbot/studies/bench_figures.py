"""bench.json's figures and the printed table of `beaconbot bench`.

Every figure is a ratio of a value to a reference measured in the same run (`_fig`:
name, value, unit, reference, ratio and, where a target is set, the target and
whether it is met). `figures(sections)` turns the sections' raw numbers (what
`beaconbot.studies.bench.run_section` returns) into the figures, section by section in
a fixed order; `table(doc)` prints them. Measuring is `beaconbot.studies.bench`'s.
"""

from __future__ import annotations


def _fig(name, value, unit, ref_name, ref_value, ref_unit, *, ratio=None, target=None,
         note=None) -> dict:
    """One figure; ratio value / ref_value unless given; target (op, bound) on the ratio."""
    if ratio is None:
        ratio = value / ref_value if ref_value else None
    f = dict(name=name, value=value, unit=unit,
             reference=dict(name=ref_name, value=ref_value, unit=ref_unit), ratio=ratio)
    if target is not None:
        op, bound = target
        f["target"] = dict(ratio=op + " " + repr(bound))
        f["meets_target"] = bool(ratio is not None and (ratio >= bound if op == ">=" else ratio <= bound))
    if note:
        f["note"] = note
    return f


def figures(sec: dict) -> list[dict]:
    """bench.json's figures from the sections' raw numbers."""
    out = []
    out += _physics_figures(sec.get("physics", {}))
    out += _geometric_figures(sec.get("geometric", {}))
    out += _pixels_figures(sec.get("pixels", {}))
    out += _montecarlo_figures(sec.get("montecarlo", {}))
    out += _batch_figures(sec.get("batch", {}))
    out += _batch_estimate_figures(sec.get("batch_estimate", {}))
    out += _beacons_figures(sec.get("beacons", {}))
    out += _startup_figures(sec.get("startup", {}))
    out += _layouts_figures(sec.get("layouts", {}))
    out += _outputs_figures(sec.get("outputs", {}))
    out += _memory_figures(sec)
    return out


def _physics_figures(ph: dict) -> list[dict]:
    """Bare mj_step against real time at the timestep: the real-time factor."""
    out = []
    if "steps_per_s" in ph:
        out.append(_fig("bare_physics", ph["steps_per_s"], "steps/s", "real time at the "
                        "timestep", 1.0 / ph["timestep_s"], "steps/s",
                        note="mj_step of the shipped scene with the figure_eight beacons; the "
                             "ratio is the real-time factor of bare physics"))
    return out


def _rounds_note(g: dict) -> str:
    """'; best of N rounds (median pair ratio M)' when the section ran several."""
    if g.get("rounds", 1) < 2 or "median_fraction_of_physics" not in g:
        return ""
    return (f"; best of {g['rounds']} rounds of each (median pair ratio "
            f"{g['median_fraction_of_physics']:.2f})")


def _geometric_figures(g: dict) -> list[dict]:
    """The geometric closed loop against the bare-physics limit (with and without the
    set-up) and against real time."""
    out = []
    if "sim_per_wall" in g:
        out.append(_fig("closed_loop_geometric", g["sim_per_wall"], "sim s / wall s",
                        "bare mj_step replaying the episode's voltages, same process",
                        g["physics_limit_sim_per_wall"], "sim s / wall s", target=(">=", 0.5),
                        note=f"run_episode({g['scenario']}), {g['sim_s']:.1f} sim s, "
                             f"{g['stop_reason']}" + _rounds_note(g)))
        if "loop_sim_per_wall" in g:
            out.append(_fig("closed_loop_geometric_loop_only", g["loop_sim_per_wall"],
                            "sim s / wall s", "bare mj_step replaying the episode's voltages, same process",
                            g["physics_limit_sim_per_wall"], "sim s / wall s",
                            note="from the first to the last progress tick: set-up excluded"))
        out.append(_fig("closed_loop_geometric_realtime", g["sim_per_wall"], "sim s / wall s",
                        "real time", 1.0, "sim s / wall s", target=(">=", 50.0)))
    return out


def _pixels_figures(px: dict) -> list[dict]:
    """The rendering closed loop against real time and against the bare-physics limit."""
    out = []
    if "sim_per_wall" in px:
        out.append(_fig("closed_loop_pixels_realtime", px["sim_per_wall"], "sim s / wall s",
                        "real time", 1.0, "sim s / wall s", target=(">=", 2.0),
                        note=f"{px['width']}x{px['height']} at {px['rate_hz']:g} Hz, "
                             f"{px['sim_s']:.1f} sim s"))
        out.append(_fig("closed_loop_pixels", px["sim_per_wall"], "sim s / wall s",
                        "bare mj_step replaying the episode's voltages, same process",
                        px["physics_limit_sim_per_wall"], "sim s / wall s"))
    return out


def _montecarlo_figures(mc: dict) -> list[dict]:
    """The estimator Monte Carlo against its target and against closed-loop episodes."""
    out = []
    if "runs_per_s" in mc:
        out.append(_fig("montecarlo_estimator", mc["runs_per_s"], "runs/s",
                        "target: 10,000 runs in 30 s", mc["target_runs_per_s"], "runs/s",
                        target=(">=", 1.0),
                        note=f"{mc['runs']} runs of {mc['scenario']}, filters "
                             f"{','.join(mc['filters'])}; 10,000 runs would take "
                             f"{mc['projected_10000_s']:.1f} s"))
        out.append(_fig("montecarlo_vs_closed_loop", mc["runs_per_s"], "runs/s",
                        "closed-loop physics episodes one by one", mc["closed_loop_runs_per_s"],
                        "runs/s"))
    return out


def _batch_figures(b: dict) -> list[dict]:
    """The closed-loop batch against bare Batch.step, one by one and bare mj_step; per
    wall second and, where measured, per CPU second."""
    out = []
    if "batch_steps_per_s" in b:
        what = f"{b['n']} closed-loop {b.get('task', 'beacon')} episodes"
        agree = (f"; {b['agree_with_run_episode']} of {b['compared']} agree with run_episode"
                 if "agree_with_run_episode" in b else "")
        out.append(_fig("batch_closed_loop_vs_bare_batch", b["batch_steps_per_s"], "steps/s",
                        f"bare Batch.step of the same {b['n']} episodes (recorded voltages)",
                        b["bare_batch_steps_per_s"], "steps/s", target=(">=", 0.8),
                        note=what))
        out.append(_fig("batch_closed_loop_vs_one_by_one", b["batch_steps_per_s"], "steps/s",
                        f"the same episodes one by one ({b['one_by_one']} of {b['n']}"
                        + (", run_episode)" if agree else ")"),
                        b["one_by_one_steps_per_s"], "steps/s", target=(">=", 3.0),
                        note=f"largest difference batch vs one by one: "
                             f"{b['max_abs_difference']:.2g}{agree}"))
        out.append(_fig("batch_closed_loop_vs_bare_physics", b["batch_steps_per_s"], "steps/s",
                        "bare mj_step replaying one episode", b["bare_physics_steps_per_s"],
                        "steps/s"))
        if "batch_steps_per_cpu_s" in b:
            out.append(_fig("batch_closed_loop_vs_bare_batch_cpu", b["batch_steps_per_cpu_s"],
                            "steps/CPU s", "bare Batch.step of the same episodes, per CPU "
                            "second", b["bare_batch_steps_per_cpu_s"], "steps/CPU s",
                            note="process CPU time, all threads: steadier than wall time "
                                 "on a loaded machine"))
            out.append(_fig("batch_closed_loop_vs_one_by_one_cpu", b["batch_steps_per_cpu_s"],
                            "steps/CPU s", "the same episodes one by one, per CPU second",
                            b["one_by_one_steps_per_cpu_s"], "steps/CPU s",
                            note="work per CPU second; the wall-time ratio adds the batch's "
                                 "threads"))
    return out


def _batch_estimate_figures(be: dict) -> list[dict]:
    """The open-loop estimate batch against bare Batch.step and one by one."""
    out = []
    if "batch_steps_per_s" in be:
        out.append(_fig("batch_estimate_vs_bare_batch", be["batch_steps_per_s"], "steps/s",
                        f"bare Batch.step of the same {be['n']} estimate episodes",
                        be["bare_batch_steps_per_s"], "steps/s",
                        note="open-loop estimate episodes (spin), every filter, on the "
                             "per-lane engine (each lane's own scalar parts)"))
        out.append(_fig("batch_estimate_vs_one_by_one", be["batch_steps_per_s"], "steps/s",
                        f"the same episodes one by one ({be['one_by_one']} of {be['n']}, "
                        "run_episode)", be["one_by_one_steps_per_s"], "steps/s",
                        note=f"{be['agree_with_run_episode']} of {be['compared']} agree; "
                             f"largest difference: {be['max_abs_difference']:.2g}"))
    return out


def _beacons_figures(b: dict) -> list[dict]:
    """Heap arenas of growing size: each against bare physics and real time; the growth
    of the per-step cost against the growth of the arena; the largest against 10x real
    time."""
    out = []
    rows = b.get("rows", [])
    for r in rows:
        n = r["beacons"]
        out.append(_fig(f"heap_{n}_beacons_vs_bare_physics", r["sim_per_wall"], "sim s / wall s",
                        "bare mj_step replaying its voltages, same process",
                        r["physics_limit_sim_per_wall"], "sim s / wall s",
                        note=f"{r['step_ms']:.3f} ms per control step, {r['sim_s']:.0f} sim s"))
        if r.get("growth_vs_previous") is not None:
            out.append(_fig(f"heap_{n}_beacons_cost_growth", r["cost_ratio_vs_previous"],
                            "x per step", "arena growth", r["size_ratio_vs_previous"], "x",
                            ratio=r["growth_vs_previous"], target=("<=", 1.0),
                            note="ratio: per-step cost growth / arena growth; <= 1 is no "
                                 "faster than linear"))
    if rows:
        big = rows[-1]
        out.append(_fig(f"heap_{big['beacons']}_beacons_realtime", big["sim_per_wall"],
                        "sim s / wall s", "real time", 1.0, "sim s / wall s",
                        target=(">=", 10.0), note="median of the rounds, by wall time"))
    return out


def _startup_figures(s: dict) -> list[dict]:
    """beaconbot run to its first simulated step against a bare interpreter start."""
    if "first_step_s" not in s:
        return []
    return [_fig("startup_to_first_step", s["first_step_s"], "s", "python -c pass",
                 s["interpreter_s"], "s",
                 note=f"beaconbot run {s['scenario']}; heavy modules imported by then: "
                      f"{', '.join(s['heavy_imported']) or 'none'}")]


def _layouts_figures(s: dict) -> list[dict]:
    """beaconbot layouts in batches against one episode at a time (same results)."""
    if "speedup" not in s:
        return []
    w = s["wall_s"]
    return [_fig("layouts_batched_vs_one_at_a_time", w["batched"], "wall s",
                 "the same command with --lanes 1 --jobs 1", w["one_at_a_time"], "wall s",
                 ratio=s["speedup"], target=(">=", 3.0),
                 note=f"beaconbot layouts --tasks {s['tasks']} --n {s['n']} ({s['episodes']} "
                      f"episodes); the ratio is the speed-up; same layouts.csv: "
                      f"{'yes' if s['same_results'] else 'NO'}")]


def _outputs_figures(o: dict) -> list[dict]:
    """beaconbot run with every default output against bare physics (wall and CPU time);
    the recording's and all outputs' share of the run; a long run's peak memory against
    a short one's."""
    out = []
    if "sim_per_wall" not in o:
        return out
    what = (f"beaconbot run {o['scenario']}, {o['long_s']:g} s minus {o['short_s']:g} s "
            f"simulated, median of {o['rounds']} rounds")
    ref = "bare mj_step replaying the long run's voltages, same process and round"
    lim = o["physics_limit_sim_per_wall"]
    out.append(_fig("run_with_outputs_vs_bare_physics", o["sim_per_wall"], "sim s / wall s",
                    ref, lim, "sim s / wall s", ratio=o["fraction_of_physics"],
                    target=(">=", 0.6), note=what + "; CSVs, summary.json and episode.rrd"))
    out.append(_fig("run_with_outputs_vs_bare_physics_cpu", o["fraction_of_physics_cpu"],
                    "fraction", ref + ", per CPU second (all threads)", 1.0, "fraction",
                    note="CPU time of the process: steadier than wall time on a shared machine"))
    out.append(_fig("run_without_recording_vs_bare_physics", o["sim_per_wall_without_recording"],
                    "sim s / wall s", ref, lim, "sim s / wall s",
                    ratio=o["fraction_of_physics_without_recording"],
                    note=what + "; the same runs without episode.rrd"))
    if "sim_per_wall_in_one_process" in o:
        out.append(_fig("run_in_one_process_vs_bare_physics", o["sim_per_wall_in_one_process"],
                        "sim s / wall s", ref, lim, "sim s / wall s",
                        ratio=o["fraction_of_physics_in_one_process"],
                        note=what + "; every output written by the run's own process (no "
                             "trajectory.csv or recording worker)"))
    out.append(_fig("closed_loop_alone_vs_bare_physics", o["loop_sim_per_wall"],
                    "sim s / wall s", ref, lim, "sim s / wall s",
                    ratio=o["loop_fraction_of_physics"],
                    note="run_episode of the same scenario, no files: the outputs' floor"))
    out.append(_fig("recording_share_of_run", o["recording_share"], "fraction of wall s",
                    "the run's wall time", 1.0, "fraction", target=("<=", 0.15),
                    note="1 - wall(without the recording) / wall(with it), long minus short; "
                         f"by CPU time {o['recording_share_cpu']:.3f}; the main thread's own "
                         f"time in it: {100 * o['recording_main_thread_share']:.1f} %"))
    out.append(_fig("outputs_share_of_run", o["outputs_share"], "fraction of wall s",
                    "the run's wall time", 1.0, "fraction",
                    note="1 - wall(the loop alone) / wall(with every output); by CPU time "
                         f"{o['outputs_share_cpu']:.3f}"))
    m = o.get("memory")
    if m:
        out.append(_fig("peak_memory_long_run", m["peak_long_mib"], "MiB",
                        f"the same scenario for {m['short_s']:g} s", m["peak_short_mib"], "MiB",
                        target=("<=", 1.2), note=f"beaconbot run {m['scenario']}, "
                        f"{m['long_s']:g} s simulated, peak resident memory of its process "
                        "tree (the run and its workers, sampled every 20 ms)"
                        + (f"; the run's process alone {m['run_process_peak_long_mib']:.0f} vs "
                           f"{m['run_process_peak_short_mib']:.0f} MiB"
                           if "run_process_peak_long_mib" in m else "")))
    return out


def _memory_figures(sec: dict) -> list[dict]:
    """Each section's peak RSS against its process's RSS after the common imports."""
    out = []
    for name in ("physics", "geometric", "pixels", "montecarlo", "batch", "batch_estimate"):
        s = sec.get(name, {})
        if s.get("baseline_rss_mib") and "skipped" not in s and "error" not in s:
            out.append(_fig(f"peak_memory_{name}", s["peak_rss_mib"], "MiB",
                            "the same process after its imports", s["baseline_rss_mib"], "MiB"))
    return out


def table(doc: dict) -> str:
    """The figures as a plain-text table."""
    m = doc["machine"]
    lines = [f"machine: {m['cpu_model']}, {m['cores_usable']} of {m['cores']} cores, load "
             f"{m['load_average_1_5_15']}; mujoco {m['mujoco']}, numpy {m['numpy']}"]
    hdr = f"{'figure':36s} {'value':>14s} {'unit':16s} {'reference':>14s}  {'ratio':>9s}  target"
    lines += [hdr, "-" * len(hdr)]
    for f in doc["figures"]:
        r = f["reference"]
        t = f.get("target")
        mark = "" if t is None else (t["ratio"] + ("  ok" if f["meets_target"] else "  MISS"))
        ratio = "" if f["ratio"] is None else f"{f['ratio']:.3g}"
        lines.append(f"{f['name']:36s} {f['value']:14.4g} {f['unit']:16s} {r['value']:14.4g}"
                     f"  {ratio:>9s}  {mark}")
    for name, s in doc["sections"].items():
        if "error" in s:
            lines.append(f"section {name}: ERROR {s['error'].splitlines()[0]}")
        if "skipped" in s:
            lines.append(f"section {name}: skipped ({s['skipped']})")
    return "\n".join(lines)
