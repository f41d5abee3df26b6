// Checks `armada view` from the outside, in a real browser (Debian's Chromium, driven by
// playwright-core), and checks what it showed against the run's trajectory.
//
//   node view_check.mjs --url http://127.0.0.1:PORT/ --arms N --seconds S --samples OUT.json
//                       [--screenshot OUT.png] [--min-frames-per-s F]
//     loads the page, waits for it to draw N arms, samples window.armadaView every 100 ms for
//     S seconds and writes the sampled states to OUT.json.
//   node view_check.mjs --compare OUT.json --trajectory RUN/trajectory.csv --period 0.001
//     checks every sampled arm sample against trajectory.csv's row at its step.
//
// Exits 0 on success, 1 with one line `view_check: <what failed>` otherwise.
import { createReadStream } from 'node:fs';
import { readFile, writeFile } from 'node:fs/promises';
import { createInterface } from 'node:readline';
import { chromium } from 'playwright-core';

const SAMPLE_MS = 100;
const READY_TIMEOUT_MS = 15000;
// The page polls /state.json every 40 ms (25 Hz) and draws every answer: that it asks this often
// is checked exactly (window.armadaView.poll_ms). How often it gets to draw is the host's: Chromium
// runs at normal priority beside a real-time run whose threads are SCHED_FIFO on two cores, and
// drew 24.5 frames/s on a quiet host, 11 on a slow shared one, 7.1 and 3.7 in CI. So the rate is
// reported, and what fails is a page that is not live: under 1 frame/s (--min-frames-per-s).
const MAX_POLL_MS = 40;
const DEFAULT_MIN_FRAMES_PER_S = 1;
// trajectory.csv prints about 9 significant digits (|x| < 10 m, |q| < 2π), so its values are
// within 5e-8 of the doubles the plant had; 1e-6 m and 1e-6 rad stay well above that rounding
// and well below one control step of motion while the arms move.
const MATCH_TOLERANCE = 1e-6;
const MIN_COMPARED = 10;

// The browser may reach only the view's own server; no update checks, sync or field trials.
const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                       '--disable-background-networking', '--disable-component-update', '--disable-sync'];

class CheckError extends Error {}

function fail(message) {
  throw new CheckError(message);
}

function parseArgs(argv) {
  const args = {};
  for (let i = 0; i < argv.length; i += 2) {
    const key = argv[i];
    if (!key.startsWith('--') || i + 1 >= argv.length) fail(`bad argument ${key} (see the usage at the top of view_check.mjs)`);
    args[key.slice(2)] = argv[i + 1];
  }
  return args;
}

function positiveNumber(args, name) {
  const value = Number(args[name]);
  if (!(value > 0)) fail(`--${name} must be a positive number, got ${args[name]}`);
  return value;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

function isLocal(url) {
  const { protocol, hostname } = new URL(url);
  return protocol === 'data:' || protocol === 'about:' || hostname === '127.0.0.1';
}

// ---------------------------------------------------------------- the live check

async function watch(args) {
  const url = args.url;
  const arms = positiveNumber(args, 'arms');
  const seconds = positiveNumber(args, 'seconds');
  const MIN_FRAMES_PER_S = args['min-frames-per-s'] === undefined ? DEFAULT_MIN_FRAMES_PER_S
                                                                  : positiveNumber(args, 'min-frames-per-s');
  // Over a shorter window one frame more or less moves the rate by more than the margin.
  if (seconds < 2) fail(`--seconds must be at least 2, got ${seconds}`);
  if (!url || !args.samples) fail('--url and --samples are required');
  if (!isLocal(url)) fail(`--url must be on 127.0.0.1, got ${url}`);

  // launch() gives the browser a fresh temporary profile of its own and deletes it on close.
  const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: CHROMIUM_ARGS,
                                          headless: true, timeout: 30000 });
  const problems = [];
  try {
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    // The page must be self-contained: anything it asks of another host is refused and fails the check.
    await context.route((u) => !isLocal(u.href), (route) => {
      problems.push(`the page requested ${route.request().url()}`);
      return route.abort();
    });
    const page = await context.newPage();
    page.on('pageerror', (error) => problems.push(`page error: ${error.message}`));
    page.on('console', (message) => {
      if (message.type() === 'error' && message.text().startsWith('armada view:')) problems.push(message.text());
    });
    const response = await page.goto(url, { waitUntil: 'load', timeout: READY_TIMEOUT_MS });
    if (!response || !response.ok()) fail(`GET ${url} answered ${response ? response.status() : 'nothing'}`);

    const probe = () => page.evaluate(() => ({
      poll_ms: window.armadaView ? window.armadaView.poll_ms : -1,
      frames: window.armadaView ? window.armadaView.frames : -1,
      errors: window.armadaView ? window.armadaView.errors : -1,
      rows: document.querySelectorAll('.arm-row').length,
    }));
    const readyBy = Date.now() + READY_TIMEOUT_MS;
    let seen = await probe();
    while (!(seen.frames > 0 && seen.rows === arms) && Date.now() < readyBy) {
      if (problems.length) fail(problems[0]);
      await sleep(SAMPLE_MS);
      seen = await probe();
    }
    if (seen.frames < 0) fail(`no window.armadaView after ${READY_TIMEOUT_MS / 1000} s (is ${url} the view page?)`);
    if (seen.frames === 0) fail(`the page drew no state in ${READY_TIMEOUT_MS / 1000} s (${seen.errors} failed fetches of /state.json)`);
    if (!(seen.poll_ms > 0 && seen.poll_ms <= MAX_POLL_MS)) {
      fail(`the page polls every ${seen.poll_ms} ms, expected at most ${MAX_POLL_MS} (25 Hz)`);
    }
    if (seen.rows !== arms) fail(`the page shows ${seen.rows} arm rows after ${READY_TIMEOUT_MS / 1000} s, expected ${arms}`);

    const samples = [];
    const startMs = performance.now();
    for (let next = startMs; next <= startMs + seconds * 1000; next += SAMPLE_MS) {
      await sleep(Math.max(0, next - performance.now()));
      const sample = await page.evaluate(() => {
        const v = window.armadaView;
        const d = v.drawn;
        return {
          frames: v.frames,
          errors: v.errors,
          t_s: d.t_s,
          arms: d.arms.map((a) => ({ id: a.id, step: a.step, t_s: a.t_s, p_world_m: a.p_world_m, q_rad: a.q_rad })),
        };
      });
      samples.push({ wall_s: (performance.now() - startMs) / 1000, ...sample });
      if (problems.length) fail(problems[0]);
    }

    const first = samples[0];
    const last = samples[samples.length - 1];
    const spanS = last.wall_s - first.wall_s;
    const framesPerS = (last.frames - first.frames) / spanS;
    await writeFile(args.samples, `${JSON.stringify({ url, arms, seconds, frames_per_s: framesPerS, samples }, null, 1)}\n`);
    if (args.screenshot) await page.screenshot({ path: args.screenshot });

    if (!(framesPerS >= MIN_FRAMES_PER_S)) {
      fail(`the page drew ${framesPerS.toFixed(1)} frames/s over ${spanS.toFixed(1)} s, expected at least ${MIN_FRAMES_PER_S} ` +
           `(${last.errors - first.errors} failed fetches meanwhile)`);
    }
    for (let i = 1; i < samples.length; i++) {
      if (samples[i].t_s < samples[i - 1].t_s) {
        fail(`drawn t_s went back from ${samples[i - 1].t_s} to ${samples[i].t_s} s at ${samples[i].wall_s.toFixed(1)} s`);
      }
    }
    if (!(last.t_s > first.t_s)) fail(`drawn t_s stayed at ${first.t_s} s for ${spanS.toFixed(1)} s: the run did not go on`);
    if (problems.length) fail(problems[0]);
    console.log(`view_check: ${samples.length} samples over ${spanS.toFixed(1)} s, ${framesPerS.toFixed(1)} frames/s, ` +
                `t_s ${first.t_s} → ${last.t_s} s`);
  } finally {
    await browser.close();
  }
}

// ---------------------------------------------------------------- the comparison

async function compare(args) {
  const period = positiveNumber(args, 'period');
  if (!args.trajectory) fail('--trajectory is required with --compare');
  let recorded;
  try {
    recorded = JSON.parse(await readFile(args.compare, 'utf8'));
  } catch (error) {
    fail(`cannot read ${args.compare}: ${error.message}`);
  }
  // step → the arm samples the page drew at that step (the same sample is often drawn many times).
  const wanted = new Map();
  for (const sample of recorded.samples) {
    for (const arm of sample.arms) {
      if (!(arm.step >= 0) || !arm.p_world_m || !arm.q_rad) continue;
      const key = `${arm.id}@${arm.step}`;
      if (!wanted.has(arm.step)) wanted.set(arm.step, new Map());
      wanted.get(arm.step).set(key, arm);
    }
  }

  let header = null;
  const column = (name) => {
    const index = header.indexOf(name);
    if (index < 0) fail(`${args.trajectory} has no column ${name}`);
    return index;
  };
  const seenSteps = new Set();
  let compared = 0;
  const lines = createInterface({ input: createReadStream(args.trajectory), crlfDelay: Infinity });
  for await (const text of lines) {
    if (!header) { header = text.split(','); column('t_s'); continue; }
    if (!text) continue;
    const firstComma = text.indexOf(',');
    const t = Number(text.slice(0, firstComma));
    const step = Math.round(t / period);
    // Only the first row of a step counts: the initial state may be written twice at t = 0.
    if (!wanted.has(step) || seenSteps.has(step)) continue;
    seenSteps.add(step);
    const row = text.split(',').map(Number);
    for (const arm of wanted.get(step).values()) {
      const checks = [
        ['x', arm.p_world_m[0], row[column(`arm${arm.id}_x_m`)], 'm'],
        ['y', arm.p_world_m[1], row[column(`arm${arm.id}_y_m`)], 'm'],
        ['q1', arm.q_rad[0], row[column(`arm${arm.id}_q1_rad`)], 'rad'],
        ['q2', arm.q_rad[1], row[column(`arm${arm.id}_q2_rad`)], 'rad'],
      ];
      for (const [name, shown, csv, unit] of checks) {
        if (!(Math.abs(shown - csv) <= MATCH_TOLERANCE)) {
          fail(`arm ${arm.id} step ${step}: the page drew ${name} = ${shown} ${unit}, trajectory.csv has ${csv} ` +
               `(|difference| > ${MATCH_TOLERANCE})`);
        }
      }
      compared += 1;
    }
  }
  if (!header) fail(`${args.trajectory} is empty`);
  if (compared < MIN_COMPARED) {
    fail(`only ${compared} drawn arm samples have a row in ${args.trajectory}, need at least ${MIN_COMPARED}`);
  }
  const distinct = [...wanted.values()].reduce((n, m) => n + m.size, 0);
  console.log(`view_check: ${compared} of ${distinct} drawn arm samples compared with ${args.trajectory}, all within ${MATCH_TOLERANCE}`);
}

// ---------------------------------------------------------------- main

const args = parseArgs(process.argv.slice(2));
const watching = !('compare' in args);
// Enough for the browser to start, the page to become ready and the sampling window, with room
// for a slow machine; past it something hangs, and the browser is closed by playwright's exit hook.
const hardTimeoutS = watching ? 60 + READY_TIMEOUT_MS / 1000 + (Number(args.seconds) || 0) : 300;
const timer = setTimeout(() => {
  process.stderr.write(`view_check: timed out after ${hardTimeoutS} s\n`);
  process.exit(1);
}, hardTimeoutS * 1000);
try {
  await (watching ? watch(args) : compare(args));
  clearTimeout(timer);
} catch (error) {
  clearTimeout(timer);
  const text = error instanceof CheckError ? error.message : (error && error.message || String(error)).split('\n')[0];
  process.stderr.write(`view_check: ${text}\n`);
  process.exitCode = 1;
}
