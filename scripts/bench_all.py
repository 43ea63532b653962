"""Every benchmark in one run, written up as ``BENCHMARKS.md``.

``seal_bench.py all [--quick] [--with-px4] [--only a,b] [--markdown [PATH]] [--json]`` runs each
benchmark of ``seal_bench.py`` (``BENCHMARKS`` there) one after the other, each in its own process
exactly as a user would (``python scripts/seal_bench.py <name> --json <options>``, the command is
recorded), and takes its last stdout line as its result. Real PX4 SITL (``px4``) runs only with
``--with-px4``: it needs the ``px4-sih`` helper and flies in real time. ``--quick`` passes each
benchmark its short options (a few minutes in all instead of ~30); ``--only a,b`` runs a subset.

Around every benchmark the load average is read (``/proc/loadavg``, 1 / 5 / 15 min), because the
machine may be shared and its load changes wall-clock figures; the run also records the date, the
CPU (model and cores from ``/proc/cpuinfo``), memory, Python and the git commit (with the number of
uncommitted files). Each result is judged against its targets (``TARGETS``): ``met``, ``not met``,
or ``not judged`` with the reason (a missing key, or a target that holds only at low load).

``--markdown`` writes all of it as Markdown (default ``BENCHMARKS.md`` at the repository top):
machine, then per benchmark what it measures, the command, the load before / after, the targets
next to the measured values and the whole JSON; the report itself is embedded at the end of the
file (an HTML comment), so ``--update`` can keep the sections of benchmarks not run this time
(``all --only px4 --markdown --update`` adds real PX4 to a report of the others). A benchmark
that fails is reported with its exit code and the end of its stderr; the others still run.

Last stdout line with ``--json``: ``{"date", "machine", "git", "quick", "nice", "load_avg_start",
"load_avg_end", "benchmarks": {name: {"command", "exit_code", "wall_s", "load_avg_before",
"load_avg_after", "targets": [...], "result": {...}}}, "markdown": path or null}``.
"""

from __future__ import annotations

import collections
import dataclasses
import datetime
import json
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parent
ROOT = SCRIPTS.parent
DEFAULT_MARKDOWN = ROOT / "BENCHMARKS.md"
ORDER = ("sim", "observer", "nmpc", "planner", "graph", "faults", "soak", "px4")
NEEDS_PX4 = ("px4",)

# The options each benchmark gets in a full run and with --quick (a few seconds to ~2 min each).
OPTIONS = {
    "sim": ([], ["--seconds", "20", "--repeats", "2"]),
    "observer": (["--plot", ""], ["--plot", "", "--samples", "5000"]),
    "nmpc": ([], ["--quick"]),
    "planner": ([], ["--quick"]),
    "graph": ([], ["--quick"]),
    "faults": ([], ["--quick"]),
    "soak": (["--minutes", "10"], ["--minutes", "1.5", "--sample-s", "10"]),
    "px4": ([], ["--quick"]),
}

# What each benchmark measures, in one sentence (details: scripts/bench_<name>.py).
MEASURES = {
    "sim": (
        "Simulator speed without ROS: simulated seconds per wall second of the plant (500 Hz "
        "RK4), wind and exact collision checks against 60 cylinders on `forest_wind`."
    ),
    "observer": (
        "Cost of one GPIO observer update (`Gpio.update`: discretisation, propagation, residual "
        "statistics, the bound b_bar) on 100 Hz odometry-like samples."
    ),
    "nmpc": (
        "NMPC solve time (`Nmpc.solve`: N = 20, dt = 0.05 s, real-time iteration in generated "
        "C) in closed loop over a figure-eight in 3 m/s wind, against the same problem in "
        "do-mpc + IPOPT."
    ),
    "planner": (
        "Full plans (A* + FRS + MINCO/L-BFGS + check) between seeded start/goal pairs on a "
        "40 m x 20 m forest (0.1 m voxels) with a moving obstacle and a 5 m/s wind estimate."
    ),
    "graph": (
        "The four-process node graph on `default` at real-time factor 1: command rate, dropped "
        "10 ms ticks and the loop latency (odometry published -> command taken, timed in the "
        "simulator)."
    ),
    "faults": (
        "The fault matrix against the live graph, one launcher run per case: node kills and "
        "stops, malformed messages, NaN and huge disturbance estimates, floods, Ctrl-C, bridge "
        "faults against the PX4-like endpoint."
    ),
    "soak": (
        "The graph flying the default corridor back and forth: memory growth (RSS slope) of "
        "every process, node deaths, dropped ticks and the loop latency per minute."
    ),
    "px4": (
        "Flights of `default` through the MAVLink bridge against real PX4 v1.14 SITL (SIH), a "
        "fresh boot each: success, landing and disarm, tracking error, command rate, commands "
        "at a limit, tilt."
    ),
}


@dataclasses.dataclass(frozen=True)
class Target:
    """One target of a benchmark: ``text`` as written for readers, ``key`` the JSON value shown
    next to it (or ``value(result)`` when given), ``check(result, run) -> bool | str`` (a string =
    not judged, with that reason)."""

    text: str
    key: str
    check: Callable[[dict, dict], bool | str]
    value: Callable[[dict], object] | None = None


def _cmp(key: str, op: str, bound: float) -> Callable[[dict, dict], bool | str]:
    ops = {
        ">=": lambda a: a >= bound,
        "<=": lambda a: a <= bound,
        "<": lambda a: a < bound,
        "==": lambda a: a == bound,
    }

    def check(result: dict, _run: dict) -> bool | str:
        value = result.get(key)
        if not isinstance(value, int | float) or isinstance(value, bool):
            return f"no numeric '{key}' in the result"
        return bool(ops[op](value))

    return check


def _equal_keys(key: str, other: str) -> Callable[[dict, dict], bool | str]:
    def check(result: dict, _run: dict) -> bool | str:
        if result.get(key) is None or result.get(other) is None:
            return f"no '{key}' / '{other}' in the result"
        return result[key] == result[other]

    return check


def _at_low_load(key: str, bound: float, load_max: float) -> Callable[[dict, dict], bool | str]:
    inner = _cmp(key, "<=", bound)

    def check(result: dict, run: dict) -> bool | str:
        loads = [run.get("load_avg_before", [None])[0], run.get("load_avg_after", [None])[0]]
        if any(x is None or x > load_max for x in loads):
            return f"holds at load <= {load_max:g}; the load average was {loads[0]} -> {loads[1]}"
        return inner(result, run)

    return check


def _not_injected(result: dict) -> list[str]:
    return [
        k
        for k, r in (result.get("results") or {}).items()
        if str(r.get("injected", "")).startswith("not injected")
    ]


def _all_injected(result: dict, _run: dict) -> bool | str:
    if not isinstance(result.get("results"), dict):
        return "no per-case 'results' in the result"
    return not _not_injected(result)


def _injected_count(result: dict) -> str:
    cases = result.get("results") or {}
    missed = _not_injected(result)
    return f"{len(cases) - len(missed)} of {len(cases)}" + (
        f" (not: {', '.join(missed)})" if missed else ""
    )


def _shown(t: Target, result) -> object:
    if not isinstance(result, dict):
        return None
    return t.value(result) if t.value is not None else result.get(t.key)


def _value(text: str, key: str, op: str, bound: float) -> Target:
    """Target: the result's ``key`` compared with ``bound`` (``op`` one of >=, <=, <, ==)."""
    return Target(text, key, _cmp(key, op, bound))


def _every(text: str, key: str, total: str) -> Target:
    """Target: the count ``key`` equals the total ``total`` (e.g. every case passed)."""
    return Target(text, key, _equal_keys(key, total))


TARGETS: dict[str, list[Target]] = {
    "sim": [_value("real-time factor >= 200", "real_time_factor", ">=", 200.0)],
    "observer": [],
    "nmpc": [
        _value("solve p50 <= 0.7 ms", "solve_ms_p50", "<=", 0.7),
        _value("solve p99 <= 2 ms", "solve_ms_p99", "<=", 2.0),
        _value("speed-up over do-mpc + IPOPT (p50) >= 10x", "speedup_p50", ">=", 10.0),
    ],
    "planner": [
        _value("success rate >= 0.98", "success_rate", ">=", 0.98),
        _value("plan p50 <= 20 ms", "plan_ms_p50", "<=", 20.0),
        _value("plan p99 <= 60 ms", "plan_ms_p99", "<=", 60.0),
    ],
    "graph": [
        _value("100 commands/s (>= 99.5)", "cmd_rate_hz", ">=", 99.5),
        _value("no dropped 10 ms ticks", "dropped_cmd_ticks", "==", 0),
        _value("odometry -> command p99 <= 5 ms", "odom_to_cmd_ms_p99", "<=", 5.0),
    ],
    "faults": [
        _every("every case passed", "passed", "cases"),
        _value("0 collisions", "collisions", "==", 0),
        _value("0 NaN commands", "nan_commands", "==", 0),
        _every("a summary for every case", "summaries_written", "cases"),
        Target(
            "every case's fault injected (a case the graph never reached tests nothing)",
            "injected",
            _all_injected,
            _injected_count,
        ),
    ],
    "soak": [
        _value("no node death", "deaths", "==", 0),
        _value("every process <= 0.1 MB/min (RSS slope)", "rss_growth_mb_per_min_max", "<=", 0.1),
        Target(
            "0 dropped ticks at load <= 2",
            "dropped_ticks",
            _at_low_load("dropped_ticks", 0.0, 2.0),
        ),
    ],
    "px4": [
        _every("every flight succeeded", "succeeded", "flights"),
        _every("every flight landed and disarmed", "landed_disarmed", "flights"),
        _value("tracking error avg <= 0.10 m", "tracking_err_avg_m", "<=", 0.10),
        _value(">= 90 commands/s (p50 over flights)", "cmd_rate_hz_p50", ">=", 90.0),
        _value("< 5 % of commands at a limit", "commands_at_limit_pct", "<", 5.0),
        _value("max tilt < 35 deg", "max_tilt_deg", "<", 35.0),
    ],
}


def add_arguments(p):
    p.add_argument(
        "--quick",
        action="store_true",
        help="each benchmark's short options (a few minutes in all)",
    )
    p.add_argument(
        "--with-px4",
        action="store_true",
        help="also fly real PX4 SITL (px4; needs px4-sih, real time)",
    )
    p.add_argument(
        "--only", default="", help="comma-separated benchmark names (default: all but px4)"
    )
    p.add_argument(
        "--markdown",
        nargs="?",
        const=str(DEFAULT_MARKDOWN),
        default="",
        help=f"write the report as Markdown to this path (no path: {DEFAULT_MARKDOWN.name} "
        "at the repository top)",
    )
    p.add_argument(
        "--render",
        action="store_true",
        help="rewrite the --markdown file (default BENCHMARKS.md) from its embedded report, "
        "judged against the current targets; runs nothing",
    )
    p.add_argument(
        "--update",
        action="store_true",
        help="with --markdown: keep the sections of benchmarks not run now from the existing file",
    )
    p.add_argument(
        "--timeout-s", type=float, default=3600.0, help="per benchmark wall-clock limit [s]"
    )


def chosen(only: str = "", with_px4: bool = False, available=None) -> list[str]:
    """Benchmark names to run, in ``ORDER``; ``available``: ``seal_bench.BENCHMARKS``."""
    if available is None:
        import seal_bench

        available = [n for n in seal_bench.BENCHMARKS if n != "all"]
    names = [n for n in ORDER if n in available] + sorted(set(available) - set(ORDER))
    if only:
        want = [x.strip() for x in only.split(",") if x.strip()]
        unknown = [x for x in want if x not in names]
        if unknown:
            raise ValueError(f"--only: unknown benchmark(s) {unknown}; known: {names}")
        return [n for n in names if n in want]
    return [n for n in names if with_px4 or n not in NEEDS_PX4]


def machine() -> dict:
    """CPU model and cores (``/proc/cpuinfo``), memory, kernel and Python of this machine."""
    model, logical, physical = platform.processor() or "unknown", 0, set()
    try:
        phys_id = core_id = ""
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = (x.strip() for x in line.partition(":"))
            if key == "model name":
                model = value
            elif key == "processor":
                logical += 1
            elif key == "physical id":
                phys_id = value
            elif key == "core id":
                core_id = value
                physical.add((phys_id, core_id))
    except OSError:
        pass
    mem_gb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_gb = round(int(line.split()[1]) / 1024**2, 1)
    except (OSError, ValueError):
        pass
    return {
        "cpu_model": model,
        "logical_cpus": logical or os.cpu_count(),
        "physical_cores": len(physical) or None,
        "usable_cpus": len(os.sched_getaffinity(0)),
        "memory_gb": mem_gb,
        "kernel": platform.release(),
        "python": platform.python_version(),
    }


def git_state() -> dict:
    """Commit of the checkout and how many tracked files differ from it (that work ran too)."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30
        ).stdout.strip()

    try:
        changed = [
            line
            for line in git("status", "--porcelain", "--untracked-files=no").splitlines()
            if line
        ]
        return {
            "commit": git("rev-parse", "HEAD") or None,
            "subject": _shorten(git("log", "-1", "--format=%s"), 100),
            "uncommitted_files": len(changed),
        }
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "subject": "", "uncommitted_files": None}


def _shorten(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 3].rstrip() + "..."


def load_avg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def run_one(name: str, args: list[str], timeout_s: float = 3600.0) -> dict:
    """Run ``seal_bench.py name --json args`` in its own process group (stderr streams through, its
    last 20 lines are kept); after ``timeout_s`` the group gets SIGINT, then SIGKILL."""
    cmd = [sys.executable, str(SCRIPTS / "seal_bench.py"), name, "--json", *args]
    shown = " ".join(
        ["python", "scripts/seal_bench.py", name, "--json", *(a if a else "''" for a in args)]
    )
    before, t0 = load_avg(), time.monotonic()
    tail: collections.deque[str] = collections.deque(maxlen=20)
    out: list[str] = []
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )

    def relay() -> None:
        for line in proc.stderr:
            tail.append(line.rstrip("\n"))
            print(f"  [{name}] {line}", end="", file=sys.stderr, flush=True)

    threads = [
        threading.Thread(target=relay, daemon=True),
        threading.Thread(target=lambda: out.append(proc.stdout.read()), daemon=True),
    ]
    for t in threads:
        t.start()
    try:
        code = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        code = None
    finally:
        _stop_group(proc)
    for t in threads:
        t.join(timeout=10.0)
    row = {
        "command": shown,
        "exit_code": code,
        "wall_s": round(time.monotonic() - t0, 1),
        "load_avg_before": before,
        "load_avg_after": load_avg(),
    }
    row["result"] = last_json_object("".join(out)) if code == 0 else None
    if row["result"] is None:
        row["error"] = (
            f"timed out after {timeout_s:g} s"
            if code is None
            else f"exit code {code}, no JSON object on the last stdout line"
        )
        row["stderr_tail"] = list(tail)
    return row


def last_json_object(stdout: str) -> dict | None:
    """The JSON object on the last non-empty line of ``stdout``, or None."""
    lines = [x for x in stdout.splitlines() if x.strip()]
    try:
        value = json.loads(lines[-1]) if lines else None
    except json.JSONDecodeError:
        return None
    return value if isinstance(value, dict) else None


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGINT to a benchmark process group still running (it stops its children), then SIGKILL."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=15.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass


def judge(name: str, row: dict) -> list[dict]:
    """Every target of ``name`` with the measured value and the verdict."""
    out = []
    result = row.get("result")
    for t in TARGETS.get(name, []):
        verdict = (
            t.check(result, row) if isinstance(result, dict) else "the benchmark gave no result"
        )
        if verdict is True:
            text = "met"
        elif verdict is False:
            text = "not met"
        else:
            text = f"not judged: {verdict}"
        out.append({"target": t.text, "key": t.key, "value": _shown(t, result), "verdict": text})
    return out


def run(
    quick: bool = False,
    with_px4: bool = False,
    only: str = "",
    markdown: str = "",
    update: bool = False,
    render: bool = False,
    timeout_s: float = 3600.0,
    runner: Callable[[str, list[str], float], dict] = run_one,
) -> dict:
    if render:
        return rerender(Path(markdown or DEFAULT_MARKDOWN))
    names = chosen(only, with_px4)
    if timeout_s <= 0:
        raise ValueError(f"--timeout-s must be > 0, got {timeout_s}")
    report = {
        "date": _now(),
        "machine": machine(),
        "git": git_state(),
        "quick": quick,
        "nice": os.nice(0),
        "load_avg_start": load_avg(),
        "benchmarks": {},
    }
    for i, name in enumerate(names):
        args = OPTIONS.get(name, ([], []))[1 if quick else 0]
        print(
            f"[all {i + 1}/{len(names)}] {name} (load average {load_avg()})",
            file=sys.stderr,
            flush=True,
        )
        row = runner(name, list(args), timeout_s)
        row.update(date=_now(), commit=report["git"]["commit"], quick=quick, nice=report["nice"])
        row["targets"] = judge(name, row)
        report["benchmarks"][name] = row
        print(f"[all {i + 1}/{len(names)}] {name}: {_verdicts(row)}", file=sys.stderr, flush=True)
    report["load_avg_end"] = load_avg()
    report["markdown"] = None
    if markdown:
        path = Path(markdown)
        if update:
            report = merged(read_report(path), report)
        path.write_text(to_markdown(report))
        report["markdown"] = str(path)
        print(f"[all] wrote {path}", file=sys.stderr, flush=True)
    return report


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")


REPORT_MARK = "<!-- seal-bench-report "


def read_report(path: Path) -> dict | None:
    """The report embedded at the end of a Markdown file written by :func:`to_markdown` (None if
    the file does not exist or holds none)."""
    try:
        text = path.read_text()
    except (FileNotFoundError, NotADirectoryError):
        return None
    start = text.rfind(REPORT_MARK)
    end = text.rfind(" -->")
    if start < 0 or end < start:
        return None
    try:
        report = json.loads(text[start + len(REPORT_MARK) : end])
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: the embedded report is not valid JSON ({e})") from None
    return report if isinstance(report, dict) and "benchmarks" in report else None


def merged(old: dict | None, new: dict) -> dict:
    """``new`` with the benchmarks of ``old`` it did not run (each keeps its own date, commit and
    load), in the order of ``ORDER``."""
    if not old:
        return new
    rows = {**old.get("benchmarks", {}), **new["benchmarks"]}
    order = [n for n in ORDER if n in rows] + sorted(set(rows) - set(ORDER))
    return {**new, "benchmarks": {n: rows[n] for n in order}, "merged_from": old.get("date")}


def rerender(path: Path) -> dict:
    """Rewrite ``path`` from the report embedded in it, the stored results judged against the
    current ``TARGETS`` (after a change of the targets or of the layout); runs no benchmark."""
    report = read_report(path)
    if report is None:
        raise ValueError(f"{path}: no embedded report to render (write one with --markdown)")
    for name, row in report["benchmarks"].items():
        row["targets"] = judge(name, row)
    path.write_text(to_markdown(report))
    return {**report, "markdown": str(path)}


def _verdicts(row: dict) -> str:
    if row.get("result") is None:
        return f"FAILED ({row.get('error')})"
    v = [t["verdict"] for t in row["targets"]]
    return f"{v.count('met')} of {len(v)} targets met" if v else "done (no targets)"


def _describe(name: str) -> str:
    return (
        MEASURES.get(name, f"See `scripts/bench_{name}.py`.")
        + f" Details: `scripts/bench_{name}.py`."
    )


def _load(x: list[float]) -> str:
    return " / ".join(f"{v:g}" for v in x)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "-" if value is None else f"{value}"


def _section(name: str, row: dict) -> list[str]:
    lines = [
        f"## `{name}`",
        "",
        _describe(name),
        "",
        f"Command: `{row['command']}`  ",
        f"Finished {row.get('date', '?')} at commit `{str(row.get('commit'))[:12]}`, niceness "
        f"{row.get('nice', '?')}{' (--quick options)' if row.get('quick') else ''}.  ",
        f"Wall time {row['wall_s']} s; load average (1 / 5 / 15 min) before "
        f"{_load(row['load_avg_before'])}, after {_load(row['load_avg_after'])}.",
        "",
    ]
    if row.get("targets"):
        lines += ["| target | measured | verdict |", "|---|---|---|"]
        lines += [
            f"| {t['target']} | `{t['key']}` = {_fmt(t['value'])} | {t['verdict']} |"
            for t in row["targets"]
        ]
        lines.append("")
    else:
        lines += ["No target: the figures are reported for reference.", ""]
    if row.get("result") is None:
        lines += [
            f"**Failed**: {row.get('error')}. End of its stderr:",
            "",
            "```",
            *row.get("stderr_tail", []),
            "```",
            "",
        ]
    else:
        lines += ["```json", json.dumps(row["result"], indent=1, sort_keys=False), "```", ""]
    return lines


def _px4_howto() -> list[str]:
    lines = [
        "## `px4`",
        "",
        _describe("px4"),
        "",
        "Not part of this run: it needs real PX4 v1.14 SITL (the `px4-sih` helper, "
        "`$SEAL_PX4_SIH` or `../shared/px4-sih/px4-sih`) and flies in real time. Run it with",
        "",
        "```bash",
        "nice -n 10 .venv/bin/python scripts/seal_bench.py px4 --json   # 5 flights",
        "# the same, added to this file (the other sections are kept):",
        "nice -n 10 .venv/bin/python scripts/seal_bench.py all --only px4 --markdown --update",
        "```",
        "",
        "Targets:",
        "",
    ]
    lines += [f"* {t.text} (`{t.key}`)" for t in TARGETS["px4"]]
    return lines + [""]


def to_markdown(report: dict) -> str:
    """The report as Markdown (the layout of ``BENCHMARKS.md``)."""
    m, g = report["machine"], report["git"]
    mode = "`--quick`" if report["quick"] else "full options"
    lines = [
        "# Benchmarks",
        "",
        "Generated by `nice -n 10 .venv/bin/python scripts/seal_bench.py all --markdown` "
        "(run it again to refresh). Wall-clock figures depend on the machine and on what else "
        "runs on it, so the load average is recorded around every benchmark. Lockstep "
        "experiments (`scripts/seal_experiment.py`) count iterations, not time; their results "
        "are in the READMEs.",
        "",
        f"* Date: {report['date']} ({mode}; the benchmarks ran at niceness {report.get('nice')})"
        + (
            f"; sections not run then are kept from the report of {report['merged_from']} "
            "(each names its own date and commit)"
            if report.get("merged_from")
            else ""
        ),
        f"* Machine: {m['cpu_model']}, {m['logical_cpus']} logical CPUs "
        f"({m['physical_cores'] or '?'} physical cores, {m['usable_cpus']} usable by this "
        f"process), {m['memory_gb']} GB, Linux {m['kernel']}, Python {m['python']}",
        f"* Load average (1 / 5 / 15 min): {_load(report['load_avg_start'])} at the start, "
        f"{_load(report['load_avg_end'])} at the end",
        f"* Commit: `{g['commit']}` ({g['subject']}); tracked files with uncommitted changes: "
        f"{g['uncommitted_files']}",
        "",
        "| benchmark | targets | finished | wall [s] | load before -> after (1 min) |",
        "|---|---|---|---|---|",
    ]
    for name, row in report["benchmarks"].items():
        lines.append(
            f"| [`{name}`](#{name}) | {_verdicts(row)} | {row.get('date', '?')} | "
            f"{row['wall_s']} | {row['load_avg_before'][0]} -> {row['load_avg_after'][0]} |"
        )
    lines.append("")
    for name, row in report["benchmarks"].items():
        lines += _section(name, row)
    if "px4" not in report["benchmarks"]:
        lines += _px4_howto()
    embedded = json.dumps(report, separators=(",", ":")).replace(">", "\\u003e")
    lines += ["", f"{REPORT_MARK}{embedded} -->"]
    return "\n".join(lines).rstrip() + "\n"
