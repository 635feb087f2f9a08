#!/usr/bin/python3
"""results/tracking.md from marangoni_bench_tracking's JSON lines.

usage: report_tracking.py out.md hold.txt run.jsonl [busy.jsonl]
       report_tracking.py --dish out.md run.jsonl...
run.jsonl: the suite without a deadline (reproducible tracking figures);
busy.jsonl: the suite with the anytime deadline while a CPU-bound process
runs on one core (the timing figures). hold.txt: `marangoni mpc` output of
scenarios/hold_pulse_sum.toml.
--dish: results/tracking_dish.md, the suite on the real dish
(scenarios/dish_suite_*.toml, `--box -8,-6,8,6`): a summary and one row per
case of every run file, in the order given; $DISH_NOTE, if set, follows the summary.
"""
import datetime, json, os, platform, re, subprocess, sys
from collections import OrderedDict


def load(path):
    return [json.loads(l) for l in open(path) if l.strip().startswith('{')]


def cpu():
    for line in open('/proc/cpuinfo'):
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return platform.processor()


def isa():
    flags = open('/proc/cpuinfo').read()
    for f in ('avx512f', 'avx2', 'sse4_2'):
        if re.search(r'\b%s\b' % f, flags):
            return f.upper().replace('_', '.')
    return 'baseline'


def compiler():
    try:
        return subprocess.run(['c++', '--version'], capture_output=True, text=True).stdout.splitlines()[0]
    except Exception:
        return '?'


def table(rows, timing):
    groups = OrderedDict()
    for r in rows:
        groups.setdefault((r['model'], r['condition'], r['parametrisation'], r['class']), []).append(r)
    out = ['| model | condition | parametrisation | class | cases | reached the end | max \\|n\\| after the approach [mm] | rejoined by s [mm] | time to the end [s] | mean speed [mm/s] |' +
           (' solves within T_MPC | stopped by the deadline | median / max solve [ms] |' if timing else ''),
           '|---|---|---|---|---|---|---|---|---|---|' + ('---|---|---|' if timing else '')]
    for (model, cond, par, cls), rs in groups.items():
        ok = sum(1 for r in rs if r['passed'])
        reached = sum(1 for r in rs if r['reached_end'] and not r['left_dish'])
        n = max(r['max_abs_n'] for r in rs) * 1e3
        off = [r for r in rs if r['start_offset'] > 1e-3]
        rejoin = '%.2f' % (max(r['approach_s'] for r in off) * 1e3) if off else '-'
        t = max(r['time'] for r in rs)
        v = sum(r['mean_speed'] for r in rs) / len(rs) * 1e3
        line = '| %s | %s | %s | %s | %d | %s%d/%d%s | %s%.2f%s | %s | %.1f | %.2f |' % (
            model, cond, par, cls, len(rs), '' if reached == len(rs) else '**', reached, len(rs),
            '' if reached == len(rs) else '**', '**' if n > 1.0 else '', n, '**' if n > 1.0 else '', rejoin, t, v)
        if timing:
            fit = sum(r['fitted_fraction'] * r['solves'] for r in rs) / max(1, sum(r['solves'] for r in rs))
            cut = sum(r['deadline_fraction'] * r['solves'] for r in rs) / max(1, sum(r['solves'] for r in rs))
            med = sorted(r['median_solve'] for r in rs)[len(rs) // 2] * 1e3
            mx = max(r['max_solve'] for r in rs) * 1e3
            line += ' %.1f %% | %.1f %% | %.2f / %.2f |' % (100 * fit, 100 * cut, med, mx)
        out.append(line)
    return out


def summary(rows):
    out = []
    keys = OrderedDict()
    for r in rows:
        keys.setdefault((r['model'], r['condition'], r['parametrisation']), []).append(r)
    out.append('| model | condition | parametrisation | passed | worst max \\|n\\| [mm] |')
    out.append('|---|---|---|---|---|')
    for (m, c, p), rs in keys.items():
        ok = sum(r['passed'] for r in rs)
        out.append('| %s | %s | %s | %s%d/%d%s | %.2f |' % (m, c, p, '' if ok == len(rs) else '**', ok, len(rs),
                                                         '' if ok == len(rs) else '**', max(r['max_abs_n'] for r in rs) * 1e3))
    return out


def machine():
    return 'Machine: %s, %s (%s), %d logical CPUs, %s, date %s.' % (
        platform.machine(), cpu(), isa(), os.cpu_count() or 0, compiler(),
        datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'))


def how_failed(r):
    if r['passed']:
        return ''
    why = []
    if r['left_dish']:
        why.append('left the dish')
    if r['lost']:
        why.append('left the corridor')
    elif r['max_abs_n'] > 1e-3:
        why.append('max |n| > 1 mm')
    if not r['reached_end']:
        why.append('did not reach the end')
    if r['start_offset'] > 1e-3 and r['approach_s'] > 3e-3:
        why.append('rejoined late')
    return ', '.join(why)


def case_table(rows):
    out = ['| case | class | passed | max \\|n\\| [mm] | failure | time [s] | mean speed [mm/s] | solves | '
           'within T_MPC | stopped by the deadline | median / max solve [ms] | wall [s] | threads |',
           '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        ok = r['passed']
        out.append('| %s | %s | %s | %s%.3f%s | %s | %.2f | %.2f | %d | %.1f %% | %.1f %% | %.1f / %.1f | %.1f | %d |' % (
            r['case'], r['class'], 'yes' if ok else '**no**', '' if r['max_abs_n'] <= 1e-3 else '**',
            r['max_abs_n'] * 1e3, '' if r['max_abs_n'] <= 1e-3 else '**', how_failed(r) or '-', r['time'],
            r['mean_speed'] * 1e3, r['solves'], 100 * r['fitted_fraction'], 100 * r['deadline_fraction'],
            r['median_solve'] * 1e3, r['max_solve'] * 1e3, r['wall_time'], r['threads']))
    return out


def dish_summary(groups):
    out = ['| scenario | model | condition | parametrisation | deadline | passed | worst max \\|n\\| [mm] | '
           'worst max \\|n\\| of the passed [mm] | solves within T_MPC (all solves) | median / max solve [ms] | wall, all cases [s] |',
           '|---|---|---|---|---|---|---|---|---|---|---|']
    for (scen, model, cond, par, deadline), rs in groups.items():
        ok = [r for r in rs if r['passed']]
        solves = sum(r['solves'] for r in rs)
        fit = sum(r['fitted_fraction'] * r['solves'] for r in rs) / max(1, solves)
        med = sorted(r['median_solve'] for r in rs)[len(rs) // 2] * 1e3
        mx = max(r['max_solve'] for r in rs) * 1e3
        out.append('| `%s` | %s | %s | %s | %s | %s%d/%d%s | %.2f | %s | %.1f %% | %.1f / %.1f | %.0f |' % (
            os.path.basename(scen), model, cond, par, deadline, '' if len(ok) == len(rs) else '**', len(ok), len(rs),
            '' if len(ok) == len(rs) else '**', max(r['max_abs_n'] for r in rs) * 1e3,
            '%.2f' % (max(r['max_abs_n'] for r in ok) * 1e3) if ok else '-', 100 * fit, med, mx,
            sum(r['wall_time'] for r in rs)))
    return out


def dish(out_md, runs):
    groups, sources = OrderedDict(), OrderedDict()
    for path in runs:
        for r in load(path):
            d = r['deadline']
            label = '%.2g T_MPC' % d if d > 0 else 'none'
            key = (r['scenario'], r['model'], r['condition'], r['parametrisation'], label)
            groups.setdefault(key, []).append(r)
            sources.setdefault(key, path)
    lines = ['# Path following: the path suite on the real dish', '',
             machine() + ' Produced by bench/bench_tracking.cc and `bench/report_tracking.py --dish` '
             '(commands below).', '',
             'Every case of `mpc/path_library.h` (`path_suite(box, 1)`: 24 paths in 8 classes, 6 of them starting 1-2 mm '
             'off the path) in the box [-8, 8] x [-6, 6] mm (`--box -8,-6,8,6`, `io::suite_box`) at the centre of the '
             '90 mm Petri dish, on the FE plant (Crank-Nicolson on CHOLMOD over the whole Gmsh dish, '
             '`scenarios/meshes/dish_suite.msh`: 28.7k nodes, edges <= 0.2 mm over [-11, 11] x [-9, 9] mm), the MPC '
             'forecasting with the FE model\'s local forecast. `dish_suite_mpc.toml`: the MPC of `dish_sec45_mpc.toml` '
             '(the seed\'s direct x_L, Tab. 4.6-4.7: no corridor, speed-reference or heading terms, no global stage, '
             'the plain projection in the predictions). `dish_suite_track.toml`: the same plant with the `[mpc]` of '
             '`track_spectral.toml`, the base of results/tracking.md (move blocking N_c = 3, the global stage, the '
             'corridor, speed-reference and heading terms, projection). *nominal*: the controller\'s model is the '
             'plant, full state feedback; *mismatch+noise*: b_D x 0.8, c_D x 1.2, r_L x 1.2 in the controller and a '
             'camera with sigma = 0.05 mm behind an alpha-beta observer. A case passes when the droplet reaches the '
             'path\'s end, never leaves the dish, keeps max |n| <= 1 mm once the approach is over ("left the '
             'corridor": |n| > 1 mm after it), and (a start more than 1 mm off) rejoins within the first 3 mm of path. '
             'Tracking figures are from the truth. T_MPC = 30 ms; "within T_MPC" is the share of solves whose wall '
             'time fitted in it (simulated time does not wait for a solve: a longer solve is not a failure here, it '
             'would be on the rig). The solve and wall times are of this machine, 2 cores shared with other work '
             '(one prediction thread where the chooser found the second busy).', '',
             '## Summary', ''] + dish_summary(groups) + ['']
    if os.environ.get('DISH_NOTE'):
        lines += [os.environ['DISH_NOTE'], '']
    for (scen, model, cond, par, label), rs in groups.items():
        lines += ['## `%s`, %s, %s, deadline %s' % (os.path.basename(scen), cond, par, label), ''] + case_table(rs) + ['']
    lines += ['## Commands', '', '```'] + [
        'build/bench/marangoni_bench_tracking --box -8,-6,8,6 --conditions %s%s %s > %s' % (
            cond, ' --deadline 0' if label == 'none' and 'track' in scen else '', scen, path)
        for (scen, model, cond, par, label), path in sources.items()] + [
        'bench/report_tracking.py --dish %s %s' % (out_md, ' '.join(runs)), '```', '']
    open(out_md, 'w').write('\n'.join(lines))


def main():
    if sys.argv[1] == '--dish':
        dish(sys.argv[2], sys.argv[3:])
        return
    out_md, hold_txt, runs = sys.argv[1], sys.argv[2], sys.argv[3]
    busy = sys.argv[4] if len(sys.argv) > 4 else None
    rows = load(runs)
    lines = ['# Path following: the path suite', '',
             'Machine: %s, %s (%s), %s, date %s. Produced by `./run bench` '
             '(bench/bench_tracking.cc, bench/report_tracking.py).' % (
                 platform.machine(), cpu(), isa(), compiler(), datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')),
             '',
             'Every case of `mpc/path_library.h` (`path_suite(dish, 1)`: 24 paths in 8 classes, 6 of them starting 1-2 mm off the path) '
             'in closed loop on the base scenarios `scenarios/track_pulse_sum.toml` and `scenarios/track_spectral.toml`. '
             '*nominal*: the controller\'s model is the plant, full state feedback. *mismatch+noise*: the controller predicts with '
             'b_D x 0.8, c_D x 1.2 and r_L x 1.2 (the plant pushes 25 % harder, brakes 17 % less and heats a narrower spot than '
             'it thinks) and sees the droplet through a camera with sigma = 0.05 mm per axis, behind an alpha-beta observer '
             '(`mpc/observed_controller.h`). *blocks*: move blocking, N_c = 3 positions over the horizon (this issue); *single*: '
             'the seed\'s one x_L per solve, on for T_MPC (4.50)-(4.51), with the same global stage and costs. '
             'A case passes when the droplet reaches the path\'s end, never leaves the dish, keeps max |n| <= 1 mm once the '
             'approach is over, and (a start more than 1 mm off) rejoins within the first 3 mm of path. Figures are from the truth.',
             '']
    lines += ['## Summary', ''] + summary(rows) + ['']
    lines += ['## Tracking, without a deadline (reproducible: each solve bounded by the evaluation budget)', ''] + table(rows, False) + ['']
    if busy:
        brows = load(busy)
        note = os.environ.get('BUSY_NOTE', '`sh -c "while :; do :; done"` pinned to core 0 throughout')
        lines += ['## On a busy host: the anytime deadline (0.8 T_MPC) while a CPU-bound process runs on one core', '',
                  'The same cases with the wall-clock deadline, the default thread count (chosen per batch by '
                  '`kernels::ThreadChooser`) and %s. T_MPC is 40 ms (pulse sum) and 30 ms (spectral).' % note, ''] + \
                 summary(brows) + [''] + table(brows, True) + ['']
    lis = [r for r in rows if r['class'] == 'lissajous' and r['parametrisation'] == 'blocks']
    hold = open(hold_txt).read()
    m = re.search(r'RMS ([0-9.]+) mm, max ([0-9.]+) mm', hold)
    lines += ['## Against the best published closed-loop laser propulsion', '',
              'A vision-based adaptive laser propulsor of floating objects (2025) reports a Lissajous trajectory error below '
              '0.4 mm, position holding within 0.48 mm and speeds up to 13.9 mm/s.', '',
              '| figure | published | this suite |', '|---|---|---|']
    if lis:
        lines.append('| Lissajous: max lateral error [mm] | < 0.4 | %s |' % ', '.join(
            '%.2f (%s, %s)' % (r['max_abs_n'] * 1e3, r['model'], r['condition']) for r in lis))
        lines.append('| Lissajous: mean speed [mm/s] | up to 13.9 | %s |' % ', '.join(
            '%.1f' % (r['mean_speed'] * 1e3) for r in lis))
    if m:
        lines.append('| holding a point: RMS / max error [mm] | within 0.48 | %s / %s (`scenarios/hold_pulse_sum.toml`, pulse sum, nominal) |' % (m.group(1), m.group(2)))
    lines += ['', 'Our figures are in simulation (the seed\'s Tab. 3.4 droplet, 3 mW), theirs on a rig; the speed reference '
              '(`[mpc.speed]`: 8 mm/s, a_lat 5 mm/s^2, a_brake 3 mm/s^2) trades speed for the 1 mm corridor.', '']
    open(out_md, 'w').write('\n'.join(lines))


if __name__ == '__main__':
    main()
