"""Monte Carlo over seeds and controllers, in parallel processes, and summaries."""

from __future__ import annotations

import dataclasses
import gc
import math
import multiprocessing
import os
import signal
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from auvhunt.agents.estimation import estimator_class
from auvhunt.engine.process import die_with
from auvhunt.messages import OUTCOMES, Json, Scalar
from auvhunt.scenarios.schema import Scenario
from auvhunt.studies.metrics import episode
from auvhunt.studies.paper import CHOSEN_ON, TABLE4, is_paper_world
from auvhunt.studies.results import (
    ChannelSummary,
    ControllerSummary,
    EpisodeMetrics,
    Stats,
    Summary,
    no_packets,
)

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def _task(args: tuple[Scenario, int]) -> EpisodeMetrics:
    sc, seed = args
    return episode(dataclasses.replace(sc, run=dataclasses.replace(sc.run, seed=seed)))


def _worker_init(parent_pid: int) -> None:
    # An interrupt (Ctrl-C on a sweep) can reach the parent while the pool's
    # worker-handler thread is replacing workers; the replacements then wait
    # for ever on the task queue, orphaned, holding the parent's stdout open
    # (seen in the interrupted-sweep test, about 1 run in 8).
    die_with(parent_pid)
    # Ctrl-C reaches the whole foreground group: the parent alone answers it
    # (it ends the pool and says what the table holds); a worker would only
    # print a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Everything the worker inherited (the imported model, numpy, ...) is
    # moved out of the collector's sight, so a collection does not walk it
    # (nor touch, and so copy, the pages shared with the parent). An episode
    # leaves a few objects in reference cycles, yet the automatic collector,
    # run by allocation counts, walks the whole heap again and again: a worker
    # collects once after each episode instead.
    gc.freeze()
    gc.disable()


def _worker_task(item: tuple[int, tuple[Scenario, int]]) -> tuple[int, EpisodeMetrics]:
    index, args = item
    try:
        return index, _task(args)
    finally:
        gc.collect()


def worker_count(jobs: int) -> int:
    """The processes ``jobs`` asks for: 0 is one per core."""
    return jobs or os.cpu_count() or 1


class ClusterError(ConnectionError):
    """The Dask scheduler cannot be reached or used; the message says which."""


def _dask_chunk(chunk: list[tuple[int, tuple[Scenario, int]]]
                ) -> list[tuple[int, EpisodeMetrics]]:
    """A Dask worker's unit: a few (index, (scenario, seed)) runs, with the
    automatic collector off during them as in the local workers."""
    was = gc.isenabled()
    gc.disable()
    try:
        out = []
        for i, t in chunk:
            out.append((i, _task(t)))
            gc.collect(0)
        return out
    finally:
        if was:
            gc.enable()


def _on_dask(tasks: Sequence[tuple[Scenario, int]], cluster: str, chunk: int
             ) -> Iterator[tuple[int, EpisodeMetrics]]:
    """The tasks on the ``dask.distributed`` scheduler at ``cluster``, in
    chunks of ``chunk`` runs; results as chunks finish. A chunk whose worker
    dies is run again elsewhere (Dask's own rescheduling, and ``retries``)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ClusterError("--cluster needs dask and distributed: pip install "
                           "'auvhunt[cluster]'") from None
    items = list(enumerate(tasks))
    parts = [items[i:i + chunk] for i in range(0, len(items), chunk)]
    try:
        client = Client(cluster, timeout="10s")
    except OSError as exc:
        raise ClusterError(f"--cluster {cluster}: no Dask scheduler answers there "
                           f"({str(exc).splitlines()[0]})") from None
    with client:
        futures = client.map(_dask_chunk, parts, pure=False, retries=3)
        try:
            for fut in as_completed(futures):
                yield from fut.result()
        finally:
            client.cancel([f for f in futures if not f.done()])


def episodes(tasks: Sequence[tuple[Scenario, int]], jobs: int = 0,
             cluster: str | None = None, chunk: int = 1
             ) -> Iterator[tuple[int, EpisodeMetrics]]:
    """Run one in-process episode per (scenario, seed) task, on ``jobs``
    processes (0: one per core), or on the Dask scheduler at ``cluster``
    (``chunk`` runs per work unit); yield (task index, metrics) as each
    finishes, in any order."""
    if cluster:
        yield from _on_dask(tasks, cluster, chunk)
        return
    jobs = worker_count(jobs)
    if jobs == 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            yield i, _task(t)
        return
    # fork: workers inherit the imported model, so start-up costs
    # milliseconds; the context is local, nothing global is changed.
    for name in sorted({sc.fleet.estimator for sc, _ in tasks}):
        estimator_class(name)  # imported here, not once per worker
    ctx = multiprocessing.get_context("fork")
    # Small chunks: the last one finishes alone, so its size is the idle
    # tail of the other worker; a task's round trip costs far less than
    # an episode.
    chunk = max(1, len(tasks) // (jobs * 32))
    with ctx.Pool(jobs, initializer=_worker_init, initargs=(os.getpid(),)) as pool:
        yield from pool.imap_unordered(_worker_task, enumerate(tasks), chunksize=chunk)


def stats(values: Iterable[float | None], lo: float = -math.inf,
          hi: float = math.inf) -> Stats:
    """mean, median and a normal 95 % interval of the mean (None when empty),
    the interval cut to what the values can be, [``lo``, ``hi``] (a count is
    never below 0, a share never above 1)."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return {"n": 0, "mean": None, "median": None, "ci95": None}
    mean = float(v.mean())
    half = Z95 * float(v.std(ddof=1)) / math.sqrt(len(v)) if len(v) > 1 else 0.0
    return {"n": int(len(v)), "mean": mean, "median": float(np.median(v)),
            "ci95": [max(lo, mean - half), min(hi, mean + half)]}


def _never_negative(values: Iterable[float | None]) -> Stats:
    """``stats`` of values that are never negative (counts, steps, lengths, errors)."""
    return stats(values, lo=0.0)


def _shares(values: Iterable[float | None]) -> Stats:
    """``stats`` of shares, in [0, 1]."""
    return stats(values, lo=0.0, hi=1.0)


def wilson95(successes: int, runs: int) -> list[float] | None:
    """Wilson score 95 % interval of a success rate (None for no runs): unlike
    p +- z sqrt(p(1-p)/n) it stays inside [0, 1] and is not empty at 0 or n."""
    if runs == 0:
        return None
    p, z2 = successes / runs, Z95 * Z95
    centre = (p + z2 / (2 * runs)) / (1 + z2 / runs)
    half = Z95 * math.sqrt(p * (1 - p) / runs + z2 / (4 * runs * runs)) / (1 + z2 / runs)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def paired_difference95(x: Sequence[bool], y: Sequence[bool]) -> tuple[float, float, float]:
    """Success rate of ``x`` minus that of ``y`` on the same seeds, with its
    95 % interval: Newcombe's method 10 (Stat. Med. 17, 2635-2650, 1998),
    the two Wilson intervals combined with the correlation of the pairs, so
    that runs that agree narrow it. Returns (difference, low, high)."""
    if len(x) != len(y) or not x:
        raise ValueError("paired_difference95: needs two equally long, non-empty lists")
    n = len(x)
    a = sum(1 for u, v in zip(x, y, strict=True) if u and v)
    b = sum(1 for u, v in zip(x, y, strict=True) if u and not v)
    c = sum(1 for u, v in zip(x, y, strict=True) if v and not u)
    d = n - a - b - c
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson95(a + b, n) or (0.0, 1.0)
    l2, u2 = wilson95(a + c, n) or (0.0, 1.0)
    phi = 0.0
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    if margins:
        ad_bc = a * d - b * c
        # the method's continuity correction of the phi coefficient
        num = ad_bc - n / 2 if ad_bc > n / 2 else (ad_bc if ad_bc < 0 else 0.0)
        phi = num / math.sqrt(margins)
    diff = p1 - p2
    lo = diff - math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2)
                              + (u2 - p2) ** 2, 0.0))
    hi = diff + math.sqrt(max((p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1)
                              + (u1 - p1) ** 2, 0.0))
    return diff, max(lo, -1.0), min(hi, 1.0)


def summarise(results: Sequence[EpisodeMetrics], steps: int) -> ControllerSummary:
    """Aggregate the metrics of one controller's runs."""
    done = [m for m in results if m["completed"]]
    # a table written before completed_safely existed cannot say: None, not 0
    known = all("completed_safely" in m for m in results)
    safe = sum(bool(m.get("completed_safely")) for m in results)
    hulls = [m.get("safety", {}).get("hull_contacts") for m in results]
    hulls_known = bool(results) and all(h is not None for h in hulls)
    free = sum(h == 0 for h in hulls) if hulls_known else 0
    obs = [m["min_obstacle_distance_m"] for m in results
           if m["min_obstacle_distance_m"] is not None]
    ct = [m["compute_time_s"] for m in results]
    forms = [f for m in done if (f := m["formation"])]
    est = [m["estimation"] for m in results]
    return {
        "runs": len(results),
        "success_rate": len(done) / len(results) if results else 0.0,
        "success_ci95": wilson95(len(done), len(results)),
        "safe_success_rate": (safe / len(results) if results else 0.0) if known else None,
        "safe_success_ci95": wilson95(safe, len(results)) if known else None,
        "hull_contacts": _never_negative(hulls) if hulls_known else _never_negative([]),
        "hull_contact_free_rate": free / len(hulls) if hulls_known else None,
        "hull_contact_free_ci95": wilson95(free, len(hulls)) if hulls_known else None,
        "completion_step": stats((m["completion_step"] for m in done), lo=0.0, hi=float(steps)),
        # Failed runs counted as run.steps: a fair time-to-capture across methods.
        "completion_step_censored": stats(
            (m["completion_step"] if m["completed"] else steps for m in results),
            lo=0.0, hi=float(steps)),
        "centroid_step": _never_negative(m["centroid_step"] for m in results),
        "path_length_m": _never_negative(m["path_length_m"] for m in results),
        "path_to_completion_m": _never_negative(m["path_to_completion_m"] for m in done),
        "heading_deflections": _never_negative(m["heading_deflections"] for m in results),
        "min_obstacle_distance_m": {"min": min(obs) if obs else None,
                                    "mean": float(np.mean(obs)) if obs else None},
        "compute_time_s": {"total": float(sum(ct)), "mean": float(np.mean(ct)) if ct else 0.0},
        "final_formation": {
            "max_gap_deg_max": max((f["max_gap_deg"] for f in forms), default=None),
            "radius_std_m_max": max((f["radius_std_m"] for f in forms), default=None),
        },
        "live_auvs_min": min((m["live_auvs"] for m in results), default=None),
        "channel": _channel_summary(results),
        "estimation": {
            "neighbour_rmse_m": _never_negative(e.get("neighbour_rmse_m") for e in est),
            "target_rmse_m": _never_negative(e.get("target_rmse_m") for e in est),
            "target_rmse_before_detection_m": _never_negative(
                e.get("target_rmse_before_detection_m") for e in est),
            "target_rmse_after_detection_m": _never_negative(
                e.get("target_rmse_after_detection_m") for e in est)},
        "target_aoi_s": _never_negative(m.get("target_aoi_s", {}).get("mean") for m in results),
        "target_no_fix_share": _shares(m.get("target_aoi_s", {}).get("no_fix_share")
                                     for m in results),
        "connectivity": _never_negative(m.get("connectivity", {}).get("mean") for m in results),
        "connected_share": _shares(m.get("connectivity", {}).get("connected_share")
                                 for m in results),
        # of the runs that failed, how many end with an AUV out of everyone's range
        "failed_with_straggler": {
            "failed": sum(not m["completed"] for m in results),
            "with_straggler": sum(not m["completed"] and m.get("stragglers", 0) > 0
                                  for m in results)},
    }


def _channel_summary(results: Sequence[EpisodeMetrics]) -> ChannelSummary:
    """Channel counts summed over the runs; latency mean of the runs' means, max of maxes."""
    out = no_packets()
    out["sent"] = int(sum(m["channel"]["sent"] for m in results))
    out["mac_dropped"] = int(sum(m["channel"]["mac_dropped"] for m in results))
    for k in OUTCOMES:
        out[k] = int(sum(m["channel"][k] for m in results))
    latency = [m["channel"]["latency_s"] for m in results]
    means = [x for a in latency if (x := a["mean"]) is not None]
    maxes = [x for a in latency if (x := a["max"]) is not None]
    pairs = sum(out[k] for k in OUTCOMES)  # every (packet, receiver) pair settled
    return {**out, "latency_s": {"mean": float(np.mean(means)) if means else None,
                                 "max": float(max(maxes)) if maxes else None},
            "delivery_ratio": out["delivered"] / pairs if pairs else None}


def _over(s: Stats, runs: int) -> str:
    """' (n=3)' after a mean over fewer runs than the controller's, else ''."""
    return f" (n={s['n']})" if 0 < s["n"] < runs else ""


def seed_text(seeds: Sequence[int]) -> str:
    """Seeds as ranges: [0, 1, 2, 5] -> '0-2, 5'."""
    spans: list[list[int]] = []
    for seed in seeds:
        if spans and seed == spans[-1][1] + 1:
            spans[-1][1] = seed
        else:
            spans.append([seed, seed])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in spans)


def summary(sc: Scenario, results: Mapping[str, Sequence[EpisodeMetrics]]) -> Summary:
    out: Summary = {**summary_of(sc.run.name, sc.source, sc.run.steps, results),
                    "paper_world": is_paper_world(sc)}
    if out["paper_world"]:
        seeds = {m["seed"] for r in results.values() for m in r}
        out["seeds_chosen_on"] = len(seeds & set(CHOSEN_ON))
    return out


def summary_of(name: str, source: str, steps: int,
               results: Mapping[str, Sequence[EpisodeMetrics]]) -> Summary:
    """What summary.json holds: per controller the aggregates of its runs
    (``steps``: the run length a failed run counts as)."""
    seeds = sorted({m["seed"] for r in results.values() for m in r})
    return {"scenario": name, "source": source, "run_steps": steps,
            "first_seed": seeds[0] if seeds else None, "seeds": seed_text(seeds),
            "controllers": {c: summarise(r, steps) for c, r in results.items()}}


def fmt(x: Scalar, nd: int = 1) -> str:
    """A table cell: '-' for None, floats to ``nd`` decimals."""
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def value_text(v: Json) -> str:
    """An axis value as tables and figures show it (TOML spelling)."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(value_text(x) for x in v) + "]"
    return repr(v)


def as_number(v: object) -> float | None:
    """A number, or the text of one ('0.3'); None for anything else (a bool too)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        return None
    try:
        return float(v)
    except ValueError:
        return None


def shown_path(path: str) -> str:
    """A scenario path as a reader of the report can use it: relative to the
    current folder when inside it (no machine-specific prefix)."""
    p = Path(path)
    if p.is_absolute():
        try:
            return str(p.relative_to(Path.cwd()))
        except ValueError:
            pass
    return path


def rate_text(s: ControllerSummary, name: str) -> str:
    """'0.95 [0.91, 0.97]': a summary's rate ``name`` (``success``,
    ``safe_success``, ``hull_contact_free``) with its Wilson interval ('-'
    when the table could not say)."""
    rate, ci = s.get(f"{name}_rate"), s.get(f"{name}_ci95")
    if not isinstance(rate, (int, float)) or not isinstance(ci, list):
        return "-"
    return f"{rate:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"


def summary_markdown(summ: Summary) -> str:
    """A table shaped like the paper's Table 4, the paper's values beside ours."""
    name = summ["scenario"]
    # Table 4's values only beside runs of the paper's own world (an older
    # summary.json, without the key, was always shown with them)
    paper = TABLE4.get(name, {}) if summ.get("paper_world", True) else {}
    lines = [
        f"# Monte Carlo summary: {name}",
        "",
        f"Source `{shown_path(summ['source'])}`; seeds {summ.get('seeds', summ['first_seed'])}. "
        "Ours = mean over the runs (completion: completed runs; path and deflections: "
        "all runs), but the min obstacle distance: the smallest over all runs, beside "
        "the paper's of one run; "
        + ("paper = Table 4 (MATLAB, i7-8700, 100 runs)." if paper else
           "the paper columns are empty: Table 4 is of the paper's two worlds as published, "
           "and this scenario is not one of them."),
        *(["", f"{summ['seeds_chosen_on']} of these seeds are among {CHOSEN_ON.start}-"
             f"{CHOSEN_ON.stop - 1}, which the presets' gains were chosen on "
             "(docs/paper-notes.md): on them the figures flatter. Seeds nothing was chosen "
             "on: `--seeds 2000-2099`, as docs/reproduction."]
          if summ.get("seeds_chosen_on") else []),
        "",
        "| algorithm | runs | success [Wilson 95%] | safe success [Wilson 95%] "
        "| hull contacts per run | completion step ours: mean (median) [95% CI of the mean] "
        "| paper | centroid-only step ours | path length m ours | paper "
        "| path to completion m ours | heading deflections ours "
        "| paper | min obstacle dist m ours | paper (one run) | compute s per 100 runs ours "
        "| paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, s in summ["controllers"].items():
        p = paper.get(c, {})
        cs = s["completion_step"]
        ci = cs["ci95"]
        med = cs["median"]  # of whole steps: a half one between two of an even count
        half = isinstance(med, float) and not med.is_integer()
        cstr = (f"{fmt(cs['mean'])} ({fmt(med, 1 if half else 0)}) [{fmt(ci[0])}, "
                f"{fmt(ci[1])}]{_over(cs, s['runs'])}" if ci is not None else "-")
        lines.append(
            f"| {c} | {s['runs']} | {rate_text(s, 'success')} | {rate_text(s, 'safe_success')} "
            f"| {fmt(s['hull_contacts']['mean'], 2)} | {cstr} | {fmt(p.get('steps'))} "
            f"| {fmt(s['centroid_step']['mean'])}{_over(s['centroid_step'], s['runs'])} "
            f"| {fmt(s['path_length_m']['mean'], 2)} | {fmt(p.get('path_m'))} "
            f"| {fmt(s['path_to_completion_m']['mean'])}"
            f"{_over(s['path_to_completion_m'], s['runs'])} "
            f"| {fmt(s['heading_deflections']['mean'], 2)} | {fmt(p.get('deflections'))} "
            f"| {fmt(s['min_obstacle_distance_m']['min'], 2)} "
            f"| {fmt(p.get('min_obstacle_m'))} "
            f"| {fmt(100 * s['compute_time_s']['mean'], 3)} | {fmt(p.get('time_s'))} |")
    lines += ["", "Safe success: captured with no collision (hull on hull, hull on obstacle) "
              "and no breach of the safety distance over the whole run. "
              "Completion (ours): formation centre within 1 m of the target, every AUV "
              "within [0.5, 1.5] R_T of it, and the target inside the AUVs' convex hull. "
              "Centroid-only step: the paper's 1 m test alone. Path length: the paper's, "
              "over its fixed window of steps (20-40 static, 20-60 dynamic); path to "
              "completion: from the start to completion, completed runs "
              "(docs/paper-notes.md, open point 12); (n=k): a mean over the k runs "
              "that reached it, when fewer than all. Compute time: CPU time of the "
              "AUVs' decision code (its thread's: other processes' load does not "
              "count), per 100 runs (our mean run times 100, whatever "
              "the number of runs; Table 4 totals its 100 runs, in MATLAB on another "
              "machine, so the two are not a speed-up).", ""]
    return "\n".join(lines)
