#!/usr/bin/env python3
"""armada's benchmark: every figure of docs/performance.md, measured in one run beside its anchors.

Anchors, measured in the same run because this machine is shared and its speed drifts:
  - the DDS floor: ddsperf ping/pong on armada's own loopback profile (one-way latency, round trip);
  - the scheduling floor: before each real-time run, cyclictest with the plant's period, priority
    (SCHED_FIFO 50) and memory locking, for as long, idle or beside the same busy loops: how often
    a bare thread wakes more than a period late on this machine; and the host's steal time
    (/proc/stat) during the armada run itself;
  - the message pattern's floor: lockstep's messages alone (armada_pattern_floor: the plant's
    states, the agents' positions to their neighbours and commands back, on armada's topics, QoS
    and profile, with no work in any process), at every lockstep size, run in turn with armada's
    lockstep runs: the rate this host allows that pattern, which armada's own work can only lower;
  - optionally the same runs with another build (--compare BUILD_DIR, e.g. a build of the
    commit before a change), one after the other, so a change is judged against itself.

Also: the plant's checkpoint, lockstep Case 1 and real time at 1 kHz with it and with
--no-checkpoint, in turn; and one grid swept three ways in turn (the local pool, a Slurm job array
on a single-node Slurm of its own, GNU parallel over namespaced ssh hosts): each way's cost per
point, its rows checked equal to the pool's.

Measured: lockstep steps/s for 4, 6, 8, 16, 32 arms (Case 1, hexa6-mixed, generated strips), and
Case 1 again at --rt-priority 40 (SCHED_FIFO, an option of lockstep);
real time at 1 kHz and 2 kHz, idle and beside two busy loops (late / held / overrun fractions,
command round trip p50 / p99 / max, convergence); resident memory per process; `armada sim`
simulated seconds per wall second; `armada sweep` runs per second.

Prints a table and writes JSON (--json, default out/bench/bench.json). --quick runs every
measurement briefly (CI's smoke test: it checks that the benchmark runs, not how fast).
Only stdlib; DDS stays on the loopback interface (the profile armada compiles in).
"""
import argparse
import contextlib
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROFILE = os.path.join(ROOT, "deploy", "cyclonedds-loopback.xml")
# What the plant runs at in --mode realtime: its SCHED_FIFO priority and the part of a tick it
# waits for commands, read from the measured build's own `armada-plant --help` (plant_defaults),
# so they are never written here. The cyclictest anchor uses the same.
PLANT_RT_PRIORITY = None
COMMAND_DEADLINE_FRACTION = None
LOCKSTEP_FIFO_KEY = "4 at --rt-priority 40"  # Case 1 lockstep at SCHED_FIFO 40, in bench.json's lockstep
CYCLICTEST_HISTOGRAM_US = 5000  # 1 us bins up to 5 ms; later wake-ups are counted as overflows


def log(msg):
    print(msg, file=sys.stderr, flush=True)


class Busy:
    """Two busy shell loops beside a run (the interference the real-time targets name)."""

    def __init__(self, count=2):
        self.count = count
        self.procs = []

    def __enter__(self):
        for _ in range(self.count):
            self.procs.append(subprocess.Popen(["sh", "-c", "while :; do :; done"], start_new_session=True))
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def ddsperf_floor(seconds, domain):
    """One-way latency and round trip of ddsperf ping/pong on armada's profile (listener mode)."""
    exe = shutil.which("ddsperf")
    if exe is None:
        return {"error": "ddsperf not found (Debian package cyclonedds-tools)"}
    env = dict(os.environ, CYCLONEDDS_URI="file://" + PROFILE)
    pong = subprocess.Popen([exe, "-D", str(seconds + 2), "-i", str(domain), "pong"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(0.5)
        out = subprocess.run([exe, "-D", str(seconds), "-i", str(domain), "ping"], env=env, capture_output=True,
                             text=True, timeout=seconds + 30).stdout
    finally:
        pong.kill()
        pong.wait()
    # Lines like "... size 12 mean 12.6us min 9.3us 50% 12.2us 90% 12.6us 99% 17.3us max 927us cnt 39549"
    medians, p99s, counts = [], [], []
    for line in out.splitlines():
        m = re.search(r"50% ([\d.]+)us .*99% ([\d.]+)us .*cnt (\d+)", line)
        if m:
            medians.append(float(m.group(1)))
            p99s.append(float(m.group(2)))
            counts.append(int(m.group(3)))
    if len(medians) > 1:  # the first second includes discovery
        medians, p99s, counts = medians[1:], p99s[1:], counts[1:]
    if not medians:
        return {"error": "ddsperf printed no latency (discovery failed?)"}
    medians.sort()
    one_way = medians[len(medians) // 2]
    return {"one_way_p50_us": one_way, "one_way_p99_us": max(p99s), "round_trip_p50_us": 2 * one_way,
            "round_trips_per_s": max(counts)}


def steal_ms():
    """The host's steal time so far, summed over CPUs, in ms: /proc/stat's cpu line, 8th field, in
    USER_HZ jiffies (time this VM's CPUs were ready to run but the hypervisor ran something else).
    None where the kernel does not report it."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        if fields[0] != "cpu":
            return None
        return int(fields[8]) * 1000.0 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class Steal:
    """Steal time (ms, summed over CPUs) while a block runs; .ms is None where not reported."""

    def __enter__(self):
        self.ms = None
        self._start = steal_ms()
        return self

    def __exit__(self, *exc):
        end = steal_ms()
        if self._start is not None and end is not None:
            self.ms = end - self._start


_anchor_problem = []  # why cyclictest could not run, said once per bench run


def cyclictest_anchor(period_s, seconds):
    """The machine's own floor for wake-ups: one bare thread at the plant's SCHED_FIFO priority,
    memory locked, waking every period for `seconds` (cyclictest, latency histogram in 1 us bins).
    Counts the wake-ups more than a period late (what the plant counts as an overrun: both skip
    the periods a late wake-up missed, so one stall counts once) and later than the plant's
    command deadline. Where cyclictest is missing or may not use SCHED_FIFO, the numbers are None
    and "unavailable" says why (the bench goes on)."""
    interval_us = int(round(period_s * 1e6))
    duration = max(1, int(math.ceil(seconds)))
    cmd = ["cyclictest", "-m", "-p", str(PLANT_RT_PRIORITY), "-t", "1", "-i", str(interval_us), "-D", str(duration),
           "-h", str(CYCLICTEST_HISTOGRAM_US), "-q"]
    result = {"command": " ".join(cmd), "seconds": duration, "wakeups": None, "late_over_period": None,
              "late_over_deadline": None, "max_latency_us": None, "avg_latency_us": None, "steal_ms": None}

    def unavailable(why):
        if not _anchor_problem:
            _anchor_problem.append(why)
            log(f"bench: no scheduling anchor (cyclictest): {why}; its fields are null")
        return dict(result, unavailable=why)

    exe = shutil.which("cyclictest")
    if exe is None:
        return unavailable("cyclictest not found (Debian package rt-tests)")
    try:
        with Steal() as steal:
            proc = subprocess.run([exe] + cmd[1:], capture_output=True, text=True, timeout=duration + 30)
    except (OSError, subprocess.TimeoutExpired) as e:
        return unavailable(f"cyclictest failed: {e}")
    hist, header = {}, {}
    for line in proc.stdout.splitlines():
        m = re.match(r"(\d+)\s+(\d+)\s*$", line)
        if m:
            hist[int(m.group(1))] = hist.get(int(m.group(1)), 0) + int(m.group(2))
            continue
        m = re.match(r"# (Total|Min Latencies|Avg Latencies|Max Latencies|Histogram Overflows):\s*([\d.]+)", line)
        if m:
            header[m.group(1)] = float(m.group(2))
    if proc.returncode != 0 or "Total" not in header or "Histogram Overflows" not in header:
        text = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
        why = text[0].strip() if text else f"exit status {proc.returncode}"
        if "scheduling policy" in why or "capabilit" in why or "permi" in why.lower():
            why += f" (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {PLANT_RT_PRIORITY})"
        return unavailable(f"cyclictest: {why}")
    overflows = int(header["Histogram Overflows"])  # wake-ups at least CYCLICTEST_HISTOGRAM_US late

    def later_than(us):
        # A bin holds latencies truncated to whole microseconds: bin b is [b, b + 1) us.
        return overflows + sum(n for b, n in hist.items() if b >= us)

    return dict(result, wakeups=int(header["Total"]), late_over_period=later_than(interval_us),
                late_over_deadline=later_than(int(round(COMMAND_DEADLINE_FRACTION * interval_us))),
                max_latency_us=header.get("Max Latencies"), avg_latency_us=header.get("Avg Latencies"),
                steal_ms=steal.ms)


class Rss:
    """Largest resident set per armada process kind, sampled every 0.25 s while a run goes on."""

    NAMES = ("armada-plant", "armada-agent", "armada-coordinator")

    def __init__(self):
        self.max_kb = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(0.25):
            for pid in os.listdir("/proc"):
                if not pid.isdigit():
                    continue
                try:
                    with open(f"/proc/{pid}/status") as f:
                        fields = dict(line.split(":", 1) for line in f if ":" in line)
                except OSError:
                    continue
                # The kernel keeps 15 characters of a name: armada-coordina(tor).
                name = next((n for n in self.NAMES if n[:15] == fields.get("Name", "").strip()), None)
                if name and "VmRSS" in fields:
                    kb = int(fields["VmRSS"].split()[0])
                    self.max_kb[name] = max(self.max_kb.get(name, 0), kb)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def run_armada(build, args, timeout):
    start = time.monotonic()
    proc = subprocess.run([os.path.join(build, "armada")] + args, capture_output=True, text=True, timeout=timeout)
    return proc, time.monotonic() - start


def read_summary(out_dir):
    with open(os.path.join(out_dir, "summary.json")) as f:
        return json.load(f)


def scenario_with_period(src, period_s, duration_s, work):
    """Case 1 at another control period: the same file with its timing line replaced."""
    text = open(src).read()
    text = re.sub(r"control_period_s:\s*[\d.eE+-]+", f"control_period_s: {period_s}", text)
    text = re.sub(r"duration_s:\s*[\d.eE+-]+", f"duration_s: {duration_s}", text)
    path = os.path.join(work, f"case1-{int(round(1 / period_s))}hz.txtpb")
    with open(path, "w") as f:
        f.write(text)
    return path


def pattern_floor(build, scenario, steps, domain, extra=()):
    """Lockstep's message pattern of `scenario` with no work in it (armada_pattern_floor)."""
    exe = os.path.join(build, "armada_pattern_floor")
    if not os.path.exists(exe):
        return {"error": f"{exe} not found (build first: bash deploy/build.sh)"}
    try:
        proc = subprocess.run([exe, scenario, "--steps", str(steps), "--warmup", str(max(steps // 10, 10)),
                               "--domain", str(domain), *extra], capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        return {"error": "armada_pattern_floor did not finish in 600 s"}
    if proc.returncode != 0:
        return {"error": f"armada_pattern_floor exited {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"}
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    r["arm_steps_per_s"] = r["steps_per_s"] * r["arms"]
    return r


def median_of(runs):
    """The run with the median rate, with every run's rate beside it; the first failure if any."""
    failed = [r for r in runs if "error" in r]
    if failed:
        return failed[0]
    ordered = sorted(runs, key=lambda r: r["steps_per_s"])
    median = dict(ordered[len(ordered) // 2])
    median["steps_per_s_runs"] = [r["steps_per_s"] for r in runs]
    return median


def lockstep(build, scenario, steps, work, label, domain, extra=()):
    out = os.path.join(work, f"lockstep-{label}")
    period = 0.001
    proc, _ = run_armada(build, ["run", scenario, "--duration", f"{steps * period:g}", "--out", out, "--csv-every",
                                 "1000", *extra], timeout=600)
    if proc.returncode not in (0, 1):
        return {"error": f"armada run exited {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"}
    s = read_summary(out)
    t = s["timing"]
    ticks, wall = int(t["ticks"]), float(t["wall_time_s"])
    rtt = t.get("command_round_trip", {})
    return {"arms": len(s["arms"]), "steps": ticks, "wall_s": wall, "steps_per_s": ticks / wall,
            "arm_steps_per_s": ticks * len(s["arms"]) / wall, "round_trip_p50_us": rtt.get("p50_us"),
            "round_trip_p99_us": rtt.get("p99_us")}


def realtime(build, scenario, work, label, domain, busy, period_s, seconds):
    out = os.path.join(work, f"realtime-{label}")
    with Busy() if busy else contextlib.nullcontext():
        # The scheduling anchor first, beside the same loops, then armada: one after the other,
        # never together, so neither disturbs the other.
        anchor = cyclictest_anchor(period_s, seconds)
        with Rss() as rss, Steal() as steal:
            proc, _ = run_armada(build, ["run", scenario, "--mode", "realtime", "--out", out, "--csv-every", "1000"],
                                 timeout=900)
    if proc.returncode not in (0, 1):
        return {"error": f"armada run exited {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}",
                "cyclictest": anchor}
    s = read_summary(out)
    t = s["timing"]
    ticks, arms = int(t["ticks"]), len(s["arms"])
    commands = ticks * arms
    rtt = t.get("command_round_trip", {})
    sched = "unknown"
    plant_log = os.path.join(out, "logs", "plant.log")
    if os.path.exists(plant_log):
        text = open(plant_log).read()
        sched = "SCHED_FIFO" if "SCHED_FIFO" in text else "normal (real-time scheduling not permitted)"
    return {"ticks": ticks, "converged": bool(s.get("converged")),
            "late_fraction": int(t.get("missing_commands_held", 0)) / commands,
            "late_after_deadline_fraction": int(t.get("late_commands", 0)) / commands,
            "overruns": int(t.get("tick_overruns", 0)), "overrun_fraction": int(t.get("tick_overruns", 0)) / ticks,
            "round_trip_p50_us": rtt.get("p50_us"), "round_trip_p99_us": rtt.get("p99_us"),
            "round_trip_max_us": rtt.get("max_us"), "scheduling": sched, "rss_kb": rss.max_kb,
            "steal_ms": steal.ms, "cyclictest": anchor}


def no_explain(build):
    """["--no-explain"] where the build has it (a --compare build from before the reruns does not)."""
    helped = subprocess.run([os.path.join(build, "armada"), "sim", "--help"], capture_output=True, text=True)
    return ["--no-explain"] if "--no-explain" in helped.stdout else []


def sim_speed(build, scenario, duration, work):
    # --no-explain: the figure is the simulator's speed; a short run that has not converged would
    # otherwise add its confirming reruns (docs/verdicts.md) to the wall time.
    proc, wall = run_armada(build, ["sim", scenario, "--duration", f"{duration:g}", "--out",
                                    os.path.join(work, "sim"), "--csv-every", "1000", "--quiet", *no_explain(build)],
                            timeout=600)
    if proc.returncode not in (0, 1):
        return {"error": f"armada sim exited {proc.returncode}"}
    return {"simulated_s": duration, "wall_s": wall, "sim_s_per_wall_s": duration / wall}


def sweep_speed(build, scenario, points, duration, work):
    path = os.path.join(work, "bench-sweep.txtpb")
    values = ", ".join(f"{0.001 * i:g}" for i in range(points))
    with open(path, "w") as f:
        f.write(f'scenario: "{os.path.abspath(scenario)}"\n'
                f'axes {{ parameter: "neighbour_delay_s" values: [{values}] }}\n'
                f"duration_s: {duration}\n")
    proc, wall = run_armada(build, ["sweep", path, "--out", os.path.join(work, "sweep"), *no_explain(build)],
                            timeout=900)
    if proc.returncode not in (0, 1):
        return {"error": f"armada sweep exited {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"}
    return {"runs": points, "simulated_s_each": duration, "wall_s": wall, "runs_per_s": points / wall}


def generated(build, arms, pa, work):
    """A strip of `arms` arms, made by `build`'s armada scenario (the measured build's, so a
    --compare build older than the generator runs the same files)."""
    path = os.path.join(work, f"strip{arms}.txtpb")
    if os.path.exists(path):
        return path
    subprocess.run([os.path.join(build, "armada"), "scenario", "--arms", str(arms), "--pa", str(pa), "--out", path],
                   check=True, capture_output=True)
    return path


def work_dir(shared_work, build):
    """Each build its own outputs: a sweep resumes what it finds, so a shared one would be skipped."""
    work = os.path.join(shared_work, "build-" + build.strip("/").replace("/", "_"))
    os.makedirs(work, exist_ok=True)
    return work


def lockstep_interleaved(builds, args, shared_work, domain, primary):
    """Lockstep at every size for every build, run by run in turn and repeated: over the minutes
    a benchmark takes, this machine's speed drifts by more than two builds differ (one run each,
    all of one build first, once showed a build 11 % slower that alternating runs showed 6 %
    faster). Per build and size: the run with the median rate, with every run's rate beside it."""
    quick = args.quick
    scen = os.path.join(ROOT, "scenarios")
    case1 = os.path.join(scen, "paper-case1.txtpb")
    # (key in bench.json, arms, scenario, extra arguments of armada run)
    sizes = [("4", 4, case1, ()), ("6", 6, os.path.join(scen, "hexa6-mixed.txtpb"), ())]
    sizes += [(str(n), n, generated(primary, n, 0, shared_work), ()) for n in (8, 16, 32)]
    # Case 1 at SCHED_FIFO 40 (kSuggestedLockstepPriority): an option, not the default
    # (docs/operations.md). Where SCHED_FIFO is refused, the run says so and goes on at normal
    # priority, and this row is the default's.
    sizes.append((LOCKSTEP_FIFO_KEY, 4, case1, ("--rt-priority", "40")))
    repeats = 1 if quick else args.lockstep_repeats
    runs = {b: {key: [] for key, *_ in sizes} for b in builds}
    floors = {key: [] for key, *_ in sizes}  # the pattern floor: of the host, not of a build
    for rep in range(repeats):
        for key, n, path, extra in sizes:
            steps = (300 if quick else 10000) if n <= 8 else (200 if quick else 3000)
            r = pattern_floor(primary, path, steps, domain, extra)
            floors[key].append(r)
            log(f"  message pattern alone, {key} arms, run {rep + 1} of {repeats}: {r}")
            for b in builds:
                r = lockstep(b, path, steps, work_dir(shared_work, b), key.replace(" ", "-"), domain, extra)
                runs[b][key].append(r)
                log(f"  [{b}] lockstep {key} arms, run {rep + 1} of {repeats}: {r}")
    result = {b: {key: median_of(runs[b][key]) for key, *_ in sizes} for b in builds}
    return result, {key: median_of(floors[key]) for key, *_ in sizes}


def measure(build, args, shared_work, domain, lockstep_result):
    quick = args.quick
    work = work_dir(shared_work, build)
    scen = os.path.join(ROOT, "scenarios")
    case1 = os.path.join(scen, "paper-case1.txtpb")
    r = {"build": build, "lockstep": lockstep_result}
    rt_duration = 2 if quick else args.realtime_duration
    r["realtime"] = {}
    for hz in (1000, 2000):
        path = scenario_with_period(case1, 1.0 / hz, rt_duration, work)
        for busy in (False, True):
            key = f"{hz}hz-{'busy' if busy else 'idle'}"
            log(f"[{build}] realtime {key}")
            r["realtime"][key] = realtime(build, path, work, key, domain, busy, 1.0 / hz, rt_duration)
            log(f"  {r['realtime'][key]}")
    log(f"[{build}] sim and sweep")
    r["sim"] = sim_speed(build, case1, 2 if quick else 20, work)
    r["sweep"] = sweep_speed(build, case1, 2 if quick else 8, 1 if quick else 10, work)
    return r


HOSTS_PREFIX = "armbench"
HOSTS_SUBNET = "10.203.212.0/24"


def hosts_file(fixture, work):
    """Case 1 over the three namespaced hosts: plant and coordinator on h0, agents 1-2 on h1, 3-4 on h2."""
    roles = ["plant: true coordinator: true", "agents: [1, 2]", "agents: [3, 4]"]
    lines = []
    for i, line in enumerate(open(os.path.join(fixture, "hosts")).read().split("\n")):
        if not line.strip():
            continue
        name, address, _ = line.split()
        lines.append(f'host {{ name: "{name}" ssh: "{name}" address: "{address}" '
                     f'ssh_option: ["-F", "{fixture}/ssh_config"] {roles[i]} }}')
    path = os.path.join(work, "hosts.txtpb")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def across_hosts(build, args, work):
    """Case 1 across three namespaced hosts (deploy/ssh-hosts.sh: real sshd in each, armada run
    --hosts from inside h0) beside the same on one host, in turn: lockstep steps/s (medians of
    the rounds) and the real-time late fraction at 1 kHz. Skipped, with the reason, where
    namespaces or sshd cannot be made."""
    fixture = os.path.join(work, "ssh-hosts")
    up = subprocess.run(["bash", os.path.join(ROOT, "deploy", "ssh-hosts.sh"), "up", fixture, "--prefix", HOSTS_PREFIX,
                         "--subnet", HOSTS_SUBNET, "--hosts", "3"], capture_output=True, text=True, timeout=120)
    if up.returncode == 77:
        return {"skipped": up.stderr.strip()}
    if up.returncode != 0:
        return {"error": f"ssh-hosts.sh up exited {up.returncode}: {up.stderr.strip()[-300:]}"}
    try:
        hosts = hosts_file(fixture, work)
        case1 = os.path.join(ROOT, "scenarios", "paper-case1.txtpb")
        in_h0 = ["ip", "netns", "exec", f"{HOSTS_PREFIX}-h0"]
        steps = 300 if args.quick else 10000
        one, multi = [], []
        for rep in range(1 if args.quick else args.lockstep_repeats):
            for label, runs, prefix, extra in (("one host", one, [], []), ("3 hosts", multi, in_h0, ["--hosts", hosts])):
                out = os.path.join(work, f"hosts-lockstep-{len(runs)}-{label.replace(' ', '-')}")
                proc = subprocess.run(prefix + [os.path.join(build, "armada"), "run", case1, "--duration",
                                                f"{steps * 0.001:g}", "--out", out, "--csv-every", "1000",
                                                "--quiet", *extra], capture_output=True, text=True, timeout=600)
                if proc.returncode not in (0, 1):
                    return {"error": f"lockstep on {label}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}"}
                t = read_summary(out)["timing"]
                runs.append({"steps": int(t["ticks"]), "wall_s": float(t["wall_time_s"]),
                             "steps_per_s": int(t["ticks"]) / float(t["wall_time_s"])})
                log(f"  lockstep Case 1 on {label}, run {rep + 1}: {runs[-1]}")
        result = {"lockstep_one_host": median_of(one), "lockstep_three_hosts": median_of(multi)}
        seconds = 2 if args.quick else args.realtime_duration
        path = scenario_with_period(case1, 0.001, seconds, work)
        for key, prefix, extra in (("realtime_one_host", [], []), ("realtime_three_hosts", in_h0, ["--hosts", hosts])):
            out = os.path.join(work, f"hosts-{key}")
            proc = subprocess.run(prefix + [os.path.join(build, "armada"), "run", path, "--mode", "realtime", "--out",
                                            out, "--csv-every", "1000", "--quiet", *extra],
                                  capture_output=True, text=True, timeout=900)
            if proc.returncode not in (0, 1):
                return {"error": f"{key}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}"}
            s = read_summary(out)
            t = s["timing"]
            commands = int(t["ticks"]) * len(s["arms"])
            result[key] = {"ticks": int(t["ticks"]), "converged": bool(s.get("converged")),
                           "late_fraction": int(t.get("missing_commands_held", 0)) / commands,
                           "round_trip_p50_us": t.get("command_round_trip", {}).get("p50_us"),
                           "round_trip_p99_us": t.get("command_round_trip", {}).get("p99_us")}
            log(f"  {key}: {result[key]}")
        return result
    finally:
        subprocess.run(["bash", os.path.join(ROOT, "deploy", "ssh-hosts.sh"), "down", fixture, "--prefix",
                        HOSTS_PREFIX], capture_output=True, timeout=120)


def checkpoint_cost(build, args, work, domain):
    """What the plant's checkpoint (OUT/plant.journal, one batch a step) costs: lockstep Case 1
    with and without it (--no-checkpoint), in alternating rounds (medians), and the real-time late
    fraction at 1 kHz with and without it, one after the other."""
    case1 = os.path.join(ROOT, "scenarios", "paper-case1.txtpb")
    steps = 300 if args.quick else 10000
    runs = {"with": [], "without": []}
    for rep in range(1 if args.quick else args.lockstep_repeats):
        for label, extra in (("with", []), ("without", ["--no-checkpoint"])):
            r = lockstep(build, case1, steps, work, f"checkpoint-{label}-{rep}", domain, extra)
            runs[label].append(r)
            log(f"  lockstep Case 1 {label} the checkpoint, run {rep + 1}: {r}")
    result = {"lockstep_with": median_of(runs["with"]), "lockstep_without": median_of(runs["without"])}
    seconds = 2 if args.quick else args.realtime_duration
    path = scenario_with_period(case1, 0.001, seconds, work)
    for label, extra in (("with", []), ("without", ["--no-checkpoint"])):
        out = os.path.join(work, f"checkpoint-realtime-{label}")
        proc, _ = run_armada(build, ["run", path, "--mode", "realtime", "--out", out, "--csv-every", "1000", *extra],
                             timeout=900)
        if proc.returncode not in (0, 1):
            result[f"realtime_{label}"] = {"error": f"armada run exited {proc.returncode}"}
            continue
        s = read_summary(out)
        t = s["timing"]
        commands = int(t["ticks"]) * len(s["arms"])
        result[f"realtime_{label}"] = {"ticks": int(t["ticks"]),
                                       "late_fraction": int(t.get("missing_commands_held", 0)) / commands,
                                       "overruns": int(t.get("tick_overruns", 0))}
        log(f"  realtime 1 kHz {label} the checkpoint: {result[f'realtime_{label}']}")
    return result


SWEEP_HOSTS_PREFIX = "armbsw"
SWEEP_HOSTS_SUBNET = "10.203.213.0/24"


def sweep_engines(build, args, work):
    """The same grid three ways, one after the other: the local pool (--jobs 2), a Slurm job
    array on a single-node Slurm of the benchmark's own (deploy/slurm-local.sh, 2 CPUs, --wait),
    and GNU parallel over two namespaced hosts with sshd (deploy/ssh-hosts.sh, jobs 1 each): 2
    points at once in every way. Two grids: points of 0.01 simulated s, whose wall time is each
    way's own cost per point (Slurm's scheduling, parallel's ssh and rsync), and points of a few
    simulated seconds. Each way's rows must be the pool's (results.json byte for byte), else an
    error. Skipped, with the reason, where Slurm or the hosts cannot be made."""
    case1 = os.path.abspath(os.path.join(ROOT, "scenarios", "paper-case1.txtpb"))
    points = 8 if args.quick else 24
    grids = {"tiny": 0.01, "short": 1 if args.quick else 60}
    result = {"points": points, "at_once": 2}
    slurm_dir = os.path.join(work, "slurm-local")
    fixture = os.path.join(work, "sweep-hosts")
    up = subprocess.run(["bash", os.path.join(ROOT, "deploy", "slurm-local.sh"), "up", slurm_dir, "--cpus", "2"],
                        capture_output=True, text=True, timeout=120)
    slurm_env = None
    if up.returncode == 0:
        slurm_env = dict(os.environ, SLURM_CONF=os.path.join(slurm_dir, "slurm.conf"))
    elif up.returncode == 77:
        result["slurm_skipped"] = up.stderr.strip()
    else:
        return {"error": f"slurm-local.sh up exited {up.returncode}: {up.stderr.strip()[-300:]}"}
    hosts = None
    up = subprocess.run(["bash", os.path.join(ROOT, "deploy", "ssh-hosts.sh"), "up", fixture, "--prefix",
                         SWEEP_HOSTS_PREFIX, "--subnet", SWEEP_HOSTS_SUBNET, "--hosts", "3"],
                        capture_output=True, text=True, timeout=120)
    try:
        if up.returncode == 0:
            lines = [l.split() for l in open(os.path.join(fixture, "hosts")).read().splitlines() if l.strip()]
            hosts = os.path.join(work, "sweep-hosts.txtpb")
            remote = os.path.join(work, "sweep-remote")
            os.makedirs(remote, exist_ok=True)
            with open(hosts, "w") as f:
                for name, address, _ in lines[1:]:
                    f.write(f'host {{ name: "{name}" ssh: "{name}" address: "{address}" '
                            f'ssh_option: ["-F", "{fixture}/ssh_config"] workdir: "{remote}" jobs: 1 }}\n')
        elif up.returncode == 77:
            result["hosts_skipped"] = up.stderr.strip()
        else:
            return {"error": f"ssh-hosts.sh up exited {up.returncode}: {up.stderr.strip()[-300:]}"}
        in_h0 = ["ip", "netns", "exec", f"{SWEEP_HOSTS_PREFIX}-h0"]
        for grid, duration in grids.items():
            path = os.path.join(work, f"sweep-engines-{grid}.txtpb")
            values = ", ".join(f"{0.0001 * i:g}" for i in range(points))
            with open(path, "w") as f:
                f.write(f'scenario: "{case1}"\naxes {{ parameter: "neighbour_delay_s" values: [{values}] }}\n'
                        f"duration_s: {duration}\n")
            ways = [("pool", [], ["--jobs", "2"], None)]
            if slurm_env:
                ways.append(("slurm", [], ["--slurm", "--wait"], slurm_env))
            if hosts:
                ways.append(("parallel", in_h0, ["--hosts", hosts], None))
            rows = {}
            for way, prefix, extra, env in ways:
                out = os.path.join(work, f"sweep-engines-{grid}-{way}")
                start = time.monotonic()
                proc = subprocess.run(prefix + [os.path.join(build, "armada"), "sweep", path, "--out", out, "--quiet",
                                                *extra], capture_output=True, text=True, timeout=900, env=env)
                wall = time.monotonic() - start
                if proc.returncode != 0:
                    return {"error": f"{grid} sweep by {way}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}"}
                rows[way] = open(os.path.join(out, "results.json")).read()
                if rows[way] != rows["pool"]:
                    return {"error": f"{grid} sweep by {way}: results.json differs from the local pool's"}
                result[f"{grid}_{way}"] = {"simulated_s_each": duration, "wall_s": wall, "wall_s_per_point": wall / points}
                log(f"  sweep of {points} x {duration:g} s by {way}: {result[f'{grid}_{way}']}")
        return result
    finally:
        if os.path.exists(os.path.join(slurm_dir, "slurm.conf")):
            subprocess.run(["bash", os.path.join(ROOT, "deploy", "slurm-local.sh"), "down", slurm_dir],
                           capture_output=True, timeout=120)
        subprocess.run(["bash", os.path.join(ROOT, "deploy", "ssh-hosts.sh"), "down", fixture, "--prefix",
                        SWEEP_HOSTS_PREFIX], capture_output=True, timeout=120)


def chain_rate(floor):
    """Steps/s of a three-hop causal chain (state → position → command) at ddsperf's one-way latency."""
    one_way = floor.get("one_way_p50_us")
    return 1e6 / (3 * one_way) if one_way else None


def fmt(v, spec="{:.3g}"):
    return "-" if v is None else spec.format(v)


def print_table(result):
    floor = result["floor"]
    print(f"machine: {result['machine']['cpus']} CPUs, {result['machine']['kernel']}; {result['when']}")
    if "error" in floor:
        print(f"ddsperf floor: {floor['error']}")
    else:
        print(f"ddsperf floor: one-way p50 {floor['one_way_p50_us']:.1f} us (p99 {floor['one_way_p99_us']:.1f}), "
              f"round trip {floor['round_trip_p50_us']:.1f} us; a 3-hop chain at that latency: "
              f"{chain_rate(floor):.0f} steps/s")
    builds = result["runs"]
    head = "".join(f" | {os.path.basename(os.path.dirname(b['build'] + '/')) or b['build']:>22}" for b in builds)
    print(f"{'measure':<58}{head}")
    rows = [("lockstep steps/s, N = " + n, lambda b, n=n: b["lockstep"][n].get("steps_per_s"), "{:.0f}")
            for n in builds[0]["lockstep"]]
    rows += [("lockstep arm-steps/s, N = " + n, lambda b, n=n: b["lockstep"][n].get("arm_steps_per_s"), "{:.0f}")
             for n in builds[0]["lockstep"]]
    pattern = result["pattern_floor"]
    rows += [("message pattern alone steps/s, N = " + n, lambda b, n=n: pattern[n].get("steps_per_s"), "{:.0f}")
             for n in pattern]
    rows.append(("lockstep Case 1 round trip p50 us", lambda b: b["lockstep"]["4"].get("round_trip_p50_us"), "{:.0f}"))
    for key in builds[0]["realtime"]:
        rows += [
            (f"realtime {key}: late %", lambda b, k=key: 100 * b["realtime"][k].get("late_fraction", float("nan")), "{:.3f}"),
            (f"realtime {key}: overruns", lambda b, k=key: b["realtime"][k].get("overruns"), "{:.0f}"),
            (f"realtime {key}: cyclictest wake-ups > 1 period",
             lambda b, k=key: b["realtime"][k]["cyclictest"]["late_over_period"], "{:.0f}"),
            (f"realtime {key}: cyclictest wake-ups > deadline",
             lambda b, k=key: b["realtime"][k]["cyclictest"]["late_over_deadline"], "{:.0f}"),
            (f"realtime {key}: cyclictest max latency us",
             lambda b, k=key: b["realtime"][k]["cyclictest"]["max_latency_us"], "{:.0f}"),
            (f"realtime {key}: steal ms during run", lambda b, k=key: b["realtime"][k].get("steal_ms"), "{:.0f}"),
            (f"realtime {key}: rtt p50/p99/max us", lambda b, k=key: "/".join(
                fmt(b["realtime"][k].get(x), "{:.0f}") for x in ("round_trip_p50_us", "round_trip_p99_us",
                                                                  "round_trip_max_us")), "{}"),
            (f"realtime {key}: converged", lambda b, k=key: b["realtime"][k].get("converged"), "{}"),
        ]
    rows.append(("resident memory, plant / agent / coord. MB", lambda b: "/".join(
        fmt(b["realtime"]["1000hz-idle"].get("rss_kb", {}).get(n, 0) / 1024, "{:.1f}") for n in Rss.NAMES), "{}"))
    hosts = result.get("hosts", {})
    if "skipped" in hosts or "error" in hosts:
        print(f"across hosts: {hosts.get('skipped') or hosts.get('error')}")
    else:
        rows += [
            ("lockstep Case 1 steps/s, one host (same rounds)", lambda b: hosts["lockstep_one_host"]["steps_per_s"], "{:.0f}"),
            ("lockstep Case 1 steps/s, 3 namespaced hosts over ssh",
             lambda b: hosts["lockstep_three_hosts"]["steps_per_s"], "{:.0f}"),
            ("realtime 1000hz late %, one host (same round)",
             lambda b: 100 * hosts["realtime_one_host"]["late_fraction"], "{:.3f}"),
            ("realtime 1000hz late %, 3 namespaced hosts over ssh",
             lambda b: 100 * hosts["realtime_three_hosts"]["late_fraction"], "{:.3f}"),
        ]
    cp = result.get("checkpoint", {})
    if all("steps_per_s" in cp.get(k, {}) for k in ("lockstep_with", "lockstep_without")):
        rows += [
            ("lockstep Case 1 steps/s, with the checkpoint (same rounds)", lambda b: cp["lockstep_with"]["steps_per_s"], "{:.0f}"),
            ("lockstep Case 1 steps/s, --no-checkpoint", lambda b: cp["lockstep_without"]["steps_per_s"], "{:.0f}"),
        ]
    if all("late_fraction" in cp.get(k, {}) for k in ("realtime_with", "realtime_without")):
        rows += [
            ("realtime 1000hz late %, with the checkpoint", lambda b: 100 * cp["realtime_with"]["late_fraction"], "{:.3f}"),
            ("realtime 1000hz late %, --no-checkpoint", lambda b: 100 * cp["realtime_without"]["late_fraction"], "{:.3f}"),
        ]
    rows.append(("sim: simulated s per wall s", lambda b: b["sim"].get("sim_s_per_wall_s"), "{:.1f}"))
    rows.append(("sweep: runs per s", lambda b: b["sweep"].get("runs_per_s"), "{:.2f}"))
    se = result.get("sweep_engines", {})
    for grid in ("tiny", "short"):
        for way, label in (("pool", "local pool"), ("slurm", "Slurm array"), ("parallel", "GNU parallel, 2 hosts")):
            if f"{grid}_{way}" in se:
                rows.append((f"sweep s per point, {se[f'{grid}_{way}']['simulated_s_each']:g} s points, {label}",
                             lambda b, k=f"{grid}_{way}": se[k]["wall_s_per_point"], "{:.3f}"))
    for name, get, spec in rows:
        cells = ""
        for b in builds:
            try:
                v = get(b)
                cells += f" | {fmt(v, spec):>22}"
            except (KeyError, TypeError):
                cells += f" | {'-':>22}"
        print(f"{name:<58}{cells}")
    if _anchor_problem:
        print(f"scheduling anchor not measured (cyclictest rows are -): {_anchor_problem[0]}")
    lk = builds[0]["lockstep"].get("4", {})
    chain = chain_rate(floor)
    if chain and lk.get("steps_per_s"):
        print(f"lockstep Case 1 / 3-hop chain at the floor's latency: {lk['steps_per_s'] / chain:.2f}")
    fifo = builds[0]["lockstep"].get(LOCKSTEP_FIFO_KEY, {})
    if chain and fifo.get("steps_per_s"):
        print(f"lockstep Case 1 at --rt-priority 40 / 3-hop chain: {fifo['steps_per_s'] / chain:.2f}")
    for key, label in (("4", "lockstep Case 1"), (LOCKSTEP_FIFO_KEY, "lockstep Case 1 at --rt-priority 40")):
        if builds[0]["lockstep"][key].get("steps_per_s") and pattern[key].get("steps_per_s"):
            print(f"{label} / the message pattern alone: "
                  f"{builds[0]['lockstep'][key]['steps_per_s'] / pattern[key]['steps_per_s']:.2f}")
    if chain and pattern["4"].get("steps_per_s"):
        print(f"the message pattern alone, Case 1 / 3-hop chain: {pattern['4']['steps_per_s'] / chain:.2f}")
    n4, n32 = builds[0]["lockstep"].get("4", {}), builds[0]["lockstep"].get("32", {})
    if n4.get("arm_steps_per_s") and n32.get("arm_steps_per_s"):
        print(f"arm-steps/s, N = 4 over N = 32: {n4['arm_steps_per_s'] / n32['arm_steps_per_s']:.2f}")


def plant_defaults(build):
    """The plant's real-time priority and command deadline, as its --help states them."""
    text = subprocess.run([os.path.join(build, "armada-plant"), "--help"], capture_output=True, text=True).stdout
    priority = re.search(r"default (\d+) in realtime", text)
    deadline = re.search(r"--command-deadline[^\n]*=([\d.]+)$", text, re.M)
    if not priority or not deadline:
        sys.exit(f"bench: error: {build}/armada-plant --help names no real-time priority or command deadline default")
    return int(priority.group(1)), float(deadline.group(1))


def main():
    global PLANT_RT_PRIORITY, COMMAND_DEADLINE_FRACTION
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"), help="build directory to measure")
    ap.add_argument("--compare", action="append", default=[],
                    help="another build directory measured in the same run (repeatable)")
    ap.add_argument("--quick", action="store_true", help="every measurement briefly (smoke test)")
    ap.add_argument("--realtime-duration", type=float, default=60.0, help="seconds per real-time run")
    ap.add_argument("--lockstep-repeats", type=int, default=3,
                    help="lockstep runs per build and size, the builds in turn (the median is reported)")
    ap.add_argument("--domain", type=int, default=0,
                    help="DDS domain for ddsperf (default: one from this process id; armada run leases its own)")
    ap.add_argument("--json", default=os.path.join(ROOT, "out", "bench", "bench.json"), help="JSON output")
    args = ap.parse_args()
    domain = args.domain or 180 + os.getpid() % 40
    if len({os.path.abspath(b) for b in [args.build] + args.compare}) != 1 + len(args.compare):
        sys.exit("bench: error: a build directory is named twice")
    if args.lockstep_repeats < 1:
        sys.exit("bench: error: --lockstep-repeats must be at least 1")
    for b in [args.build] + args.compare:
        if not os.path.exists(os.path.join(b, "armada")):
            sys.exit(f"bench: error: {b}/armada not found (build first: bash deploy/build.sh)")
    PLANT_RT_PRIORITY, COMMAND_DEADLINE_FRACTION = plant_defaults(args.build)
    result = {"when": time.strftime("%Y-%m-%d %H:%M:%S"), "quick": args.quick,
              "machine": {"cpus": os.cpu_count(), "kernel": platform.release(), "host": platform.node()}}
    with tempfile.TemporaryDirectory(prefix="armada-bench-") as work:
        log("ddsperf floor")
        result["floor"] = ddsperf_floor(2 if args.quick else 5, domain)
        log(f"  {result['floor']}")
        primary = os.path.abspath(args.build)
        builds = [os.path.abspath(b) for b in [args.build] + args.compare]
        log("lockstep, the builds in turn")
        steps, result["pattern_floor"] = lockstep_interleaved(builds, args, work, domain, primary)
        result["runs"] = [measure(b, args, work, domain, steps[b]) for b in builds]
        log("across three namespaced hosts, beside one host")
        result["hosts"] = across_hosts(primary, args, work)
        log("the plant's checkpoint, with and without")
        result["checkpoint"] = checkpoint_cost(primary, args, work, domain)
        log("a sweep three ways: the local pool, a Slurm job array, GNU parallel over ssh hosts")
        result["sweep_engines"] = sweep_engines(primary, args, work)
    floor = result["floor"]
    pattern = result["pattern_floor"]
    lk = result["runs"][0]["lockstep"]
    for key, share in (("4", "lockstep_case1_over_pattern_floor"),
                       (LOCKSTEP_FIFO_KEY, "lockstep_case1_fifo40_over_pattern_floor")):
        result[share] = (lk[key]["steps_per_s"] / pattern[key]["steps_per_s"]
                         if "steps_per_s" in lk[key] and "steps_per_s" in pattern[key] else None)
    result["pattern_floor_case1_over_chain"] = (pattern["4"]["steps_per_s"] / chain_rate(floor)
                                                if "steps_per_s" in pattern["4"] and chain_rate(floor) else None)
    result["lockstep_case1_over_chain"] = (result["runs"][0]["lockstep"]["4"].get("steps_per_s", 0) /
                                           chain_rate(floor)) if chain_rate(floor) else None
    result["lockstep_case1_fifo40_over_chain"] = (
        result["runs"][0]["lockstep"][LOCKSTEP_FIFO_KEY].get("steps_per_s", 0) / chain_rate(floor)
    ) if chain_rate(floor) else None
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
        json.dump(result, f, indent=2)
    print_table(result)
    print(f"wrote {args.json}")
    failed = list(errors(result))
    for where, what in failed:
        print(f"bench: error: {where}: {what}", file=sys.stderr)
    if failed:
        sys.exit(1)


def errors(node, where="bench"):
    """Every measurement that could not be made (the smoke test fails on any)."""
    if isinstance(node, dict):
        if "error" in node:
            yield where, node["error"]
        for key, value in node.items():
            yield from errors(value, f"{where}.{key}")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from errors(value, f"{where}[{i}]")


if __name__ == "__main__":
    main()
