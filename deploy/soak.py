#!/usr/bin/env python3
"""armada's soak test (docs/operations.md, "Soak"): a real-time run under --respawn while a seeded
random schedule kills processes (kill -9) and freezes them (SIGSTOP, then SIGCONT), across every
kind: agents, the coordinator, the plant, the recorder. At the end it checks that

  - the run completed and converged (armada run's exit 0),
  - every step is in the trajectory exactly once, in order,
  - the record is readable (tests/js/check_mcap.mjs, an MCAP reader that shares no code with
    armada's writer, through the indexes and front to back),
  - nothing of the run is left running,

and prints the deaths survived, the freezes, the longest watchdog hold of an arm and the longest
time without a plant. Exit 0 when every check holds, 1 when one fails (it says which), 2 on bad
arguments.

  deploy/soak.sh [--minutes M] [--seed S] [--scenario FILE] [--hosts FILE] [--out DIR]

The schedule leaves the first 5 s and the last 25 s alone (the start, and time to settle into
the formation again); the first events kill one process of each kind, the rest are drawn; they
come at exponential intervals (mean 4 s), a freeze lasts 0.2-1.5 s.
With --hosts FILE the run goes across hosts and the signals reach each process on its host over
ssh, as armada reaches it (armada hosts --ssh-command)."""

import argparse
import json
import os
import random
import re
import shlex
import signal
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARMADA = os.path.join(ROOT, "build", "armada")
QUIET_START_S = 5.0  # the run's start is not disturbed: a death there is a start-up failure
SETTLE_S = 25.0      # Case 1 settles in about 14 s; the end must show the formation reached again
MEAN_GAP_S = 4.0


def fail(message):
    print(f"soak: FAILED: {message}", flush=True)
    sys.exit(1)


def schedule(seed, duration_s, arm_ids, record):
    """The events: (wall time after the run starts stepping, action, target, freeze length). The
    first events kill one process of each kind, in a seeded order, so that even a short soak has
    every kind die once; after those, the kind, the process and the action are drawn."""
    rng = random.Random(seed)
    kinds = ["plant", "coordinator", "agent"] + (["recorder"] if record else [])
    first = rng.sample(kinds, len(kinds))
    events, t = [], QUIET_START_S
    while True:
        t += rng.expovariate(1.0 / MEAN_GAP_S)
        if t > duration_s - SETTLE_S:
            return events
        kind = first.pop(0) if first else rng.choice(kinds)
        action = "kill" if len(events) < len(kinds) else rng.choice(["kill", "stop"])
        target = f"agent {rng.choice(arm_ids)}" if kind == "agent" else kind
        events.append((t, action, target, rng.uniform(0.2, 1.5) if action == "stop" else 0.0))


def program_of(target):
    return {"plant": "armada-plant", "coordinator": "armada-coordinator", "recorder": "armada-recorder"}.get(
        target, "armada-agent")


def local_pid(domain, target):
    """The pid of the run's process for `target` on this host (by its command line)."""
    program = program_of(target)
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                argv = f.read().split(b"\0")
        except OSError:
            continue
        words = [w.decode(errors="replace") for w in argv if w]
        if not words or os.path.basename(words[0]) != program:
            continue
        if "--domain" not in words or words[words.index("--domain") + 1] != str(domain):
            continue
        if target.startswith("agent ") and ("--id" not in words or words[words.index("--id") + 1] != target[6:]):
            continue
        return int(entry)
    return None


def remote_pid(out, host, target):
    """The newest pid armada tether reported for `target` in its host's log (a start again adds one)."""
    name = target.replace(" ", "-")
    try:
        with open(os.path.join(out, "logs", host, name + ".log"), errors="replace") as f:
            found = re.findall(r"runs as pid (\d+)", f.read())
    except OSError:
        return None
    return int(found[-1]) if found else None


def left_running(domain, arm_ids):
    targets = ["plant", "coordinator", "recorder"] + [f"agent {i}" for i in arm_ids]
    return [t for t in targets if local_pid(domain, t)]


class Signaller:
    """Sends a signal to a process of the run, here or (--hosts) on its host over ssh."""

    def __init__(self, args, out):
        self.args, self.out, self.ssh = args, out, {}
        self.host_of = {}  # across hosts: process → host, from armada run's own first lines

    def send(self, domain, target, sig):
        if not self.args.hosts:
            pid = local_pid(domain, target)
            if pid is None:
                return False
            try:
                os.kill(pid, sig)
                return True
            except ProcessLookupError:
                return False
        host = self.host_of[target]
        pid = remote_pid(self.out, host, target)
        if pid is None:
            return False
        if host not in self.ssh:
            line = subprocess.run([ARMADA, "hosts", self.args.hosts, self.args.scenario, "--ssh-command", host],
                                  check=True, capture_output=True, text=True).stdout
            self.ssh[host] = shlex.split(line)
        return subprocess.run(self.ssh[host] + [f"kill -{sig.value} {pid}"], capture_output=True).returncode == 0


def trajectory_steps(path, period_s):
    """Rows, and the first row whose time is not its step's (a repeat or a gap), or None."""
    with open(path) as f:
        next(f)
        rows = 0
        for k, line in enumerate(f):
            rows += 1
            t = float(line.split(",", 1)[0])
            if abs(t - k * period_s) > 1e-6 * max(1.0, k * period_s):
                return rows, k
    return rows, None


def watchdog_holds(plant_log):
    """The longest time an arm was on the watchdog's torque, from the plant's log (s)."""
    engaged, longest = {}, 0.0
    for line in open(plant_log, errors="replace"):
        m = re.search(r"arm (\d+): newest command is .* at t = ([0-9.]+) s", line)
        if m:
            engaged.setdefault(m.group(1), float(m.group(2)))
            continue
        m = re.search(r"arm (\d+): fresh commands again at t = ([0-9.]+) s", line)
        if m and m.group(1) in engaged:
            longest = max(longest, float(m.group(2)) - engaged.pop(m.group(1)))
    return longest


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=1.0, help="length of the run (default 1)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the schedule (default 1)")
    parser.add_argument("--scenario", default=os.path.join(ROOT, "scenarios", "paper-case1.txtpb"),
                        help="scenario (default Case 1; scenarios/hexa6-mixed.txtpb is the other)")
    parser.add_argument("--hosts", help="hosts file: the run goes across hosts (docs/multi-host.md)")
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "soak"), help="the run's directory")
    args = parser.parse_args()
    if args.minutes * 60 < QUIET_START_S + SETTLE_S + 5:
        parser.error(f"--minutes {args.minutes}: at least {(QUIET_START_S + SETTLE_S + 5) / 60:.2f} (the quiet start, "
                     "time to settle at the end, and some time between)")
    if not os.access(ARMADA, os.X_OK):
        parser.error(f"{ARMADA} is not built (bash deploy/build.sh)")
    duration_s = args.minutes * 60
    # The arms, as armada reads the file.
    analysis = subprocess.run([ARMADA, "analyze", args.scenario, "--json"], capture_output=True, text=True)
    if analysis.returncode != 0:
        parser.error(analysis.stderr.strip())
    arm_ids = [int(a["id"]) for a in json.loads(analysis.stdout)["arms"]]
    events = schedule(args.seed, duration_s, arm_ids, record=True)

    os.makedirs(args.out, exist_ok=True)
    log_path = os.path.join(args.out, "soak-run.log")
    command = [ARMADA, "run", args.scenario, "--mode", "realtime", "--duration", f"{duration_s:g}", "--record",
               "--respawn", "--out", args.out]
    if args.hosts:
        command += ["--hosts", args.hosts]
    print(f"soak: {' '.join(command)}\nsoak: seed {args.seed}: {len(events)} events between {QUIET_START_S:g} s and "
          f"{duration_s - SETTLE_S:g} s of a {duration_s:g} s real-time run", flush=True)
    with open(log_path, "w") as log:
        run = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    signaller = Signaller(args, args.out)

    def said():
        return open(log_path, errors="replace").read()

    # The domain, and (across hosts) where each process runs, from armada run's first lines.
    started = time.monotonic()
    domain = None
    while domain is None and run.poll() is None and time.monotonic() - started < 60:
        m = re.search(r"DDS domain (\d+)", said())
        domain = int(m.group(1)) if m else None
        time.sleep(0.05)
    if domain is None:
        fail(f"armada run did not start:\n{said()}")
    if args.hosts:
        for host, names in re.findall(r"^  (\S+) \([0-9.]+\): (.*)$", said(), re.M):
            for name in names.split(", "):
                signaller.host_of[name] = host
    # The schedule starts once every agent is ready (its log, here or fetched from its host, says
    # so): the plant starts stepping then.
    def ready(i):
        host = signaller.host_of.get(f"agent {i}", "")
        path = os.path.join(args.out, "logs", host, f"agent-{i}.log")
        return os.path.exists(path) and "ready:" in open(path, errors="replace").read()

    while run.poll() is None and not all(ready(i) for i in arm_ids) and time.monotonic() - started < 120:
        time.sleep(0.05)
    t0 = time.monotonic()
    kills = stops = 0
    for at, action, target, freeze_s in events:
        time.sleep(max(0.0, t0 + at - time.monotonic()))
        if run.poll() is not None:
            break
        if action == "kill":
            if signaller.send(domain, target, signal.SIGKILL):
                kills += 1
                print(f"soak: {time.monotonic() - t0:6.1f} s kill -9 {target}", flush=True)
        else:
            if signaller.send(domain, target, signal.SIGSTOP):
                stops += 1
                print(f"soak: {time.monotonic() - t0:6.1f} s SIGSTOP {target} for {freeze_s:.2f} s", flush=True)
                time.sleep(freeze_s)
                signaller.send(domain, target, signal.SIGCONT)
    try:
        code = run.wait(timeout=duration_s + 180)
    except subprocess.TimeoutExpired:
        run.send_signal(signal.SIGINT)
        fail(f"armada run did not end within {duration_s + 180:g} s\n{said()}")

    print(said(), end="")
    summary_path = os.path.join(args.out, "summary.json")
    if not os.path.exists(summary_path):
        fail(f"no summary (armada run exit {code})")
    summary = json.load(open(summary_path))
    period_s = float(summary["control_period_s"])
    steps = int(summary["steps"])  # the rows a complete run's trajectory has
    rows, bad_row = trajectory_steps(os.path.join(args.out, "trajectory.csv"), period_s)
    restarts = summary.get("restarts", [])
    resumes = summary.get("plant_resumes", [])
    longest_down = max((float(r.get("down_s", 0)) for r in resumes), default=0.0)
    longest_hold = watchdog_holds(os.path.join(args.out, "logs", "plant.log") if not args.hosts else
                                  os.path.join(args.out, "logs", signaller.host_of.get("plant", ""), "plant.log"))
    print(f"soak: survived {len(restarts)} deaths ({kills} kill -9 sent) and {stops} freezes; "
          f"{len(resumes)} plant resumes, the longest {longest_down:.2f} s without a plant; "
          f"longest watchdog hold of an arm {longest_hold:.3f} s")
    expect = {"channels": {f"/arm{i}/joint_state": {"schema": "armada.telemetry.JointState", "min_messages": 1}
                           for i in arm_ids}}
    expect["channels"]["/events"] = {"schema": "armada.telemetry.Event", "min_messages": 1}
    expect_path = os.path.join(args.out, "soak-expect.json")
    json.dump(expect, open(expect_path, "w"))
    check = subprocess.run(["node", os.path.join(ROOT, "tests", "js", "check_mcap.mjs"),
                            os.path.join(args.out, "record.mcap"), "--expect", expect_path],
                           capture_output=True, text=True)
    problems = []
    if code != 0:
        problems.append(f"armada run exited {code} (0 is completed and converged)")
    if rows != steps or bad_row is not None:
        problems.append(f"the trajectory has {rows} rows for {steps} steps" +
                        (f", row {bad_row} out of step" if bad_row is not None else ""))
    if check.returncode != 0:
        problems.append(f"the record is not readable: {(check.stdout + check.stderr).strip()}")
    if len(restarts) < kills:
        problems.append(f"{kills} processes killed, {len(restarts)} restarts in the summary")
    time.sleep(0.5)
    if left := left_running(domain, arm_ids):
        problems.append(f"processes left running: {left}")
    if problems:
        fail("; ".join(problems))
    print("soak: passed: completed and converged, every step once, the record readable, nothing left running")


if __name__ == "__main__":
    main()
