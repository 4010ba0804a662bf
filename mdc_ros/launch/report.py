"""What the launcher shows: the status line, the summary at the end, the CSV and the plot."""

import collections
import sys

import numpy as np

from ..core.law import angles_text
from ..core.obstacles import obstacles_of
from ..core.reach import point_text
from ..interface import params
from ..interface.params import Mode
from ..protocol.clock import seconds
from ..protocol.physics import contact_text
from ..protocol.report import plural


def run_clock(mode):
    """The clock of the run's times t=...: 'sim time' in lockstep, 'run time' in realtime (the
    wall time since the first state)."""
    return 'sim time' if mode == Mode.LOCKSTEP else 'run time'


def carry_on(others, module):
    """What follows an end that is not restarted: ``others`` are the names still running (the
    other modules, for a ``module``; else every other supervised process)."""
    if not others:
        return 'no module is left running' if module else 'nothing else is left running'
    return f'{others[0]} carries on' if len(others) == 1 else 'the others carry on'


def format_eigs(values, classes):
    return ', '.join(f'{v.real:+.4f}{v.imag:+.4f}j ({c})' for v, c in zip(values, classes,
                                                                          strict=True))


UNSTABLE_ON_THE_WAY = '(unstable on the way is allowed: docs/topology.md)'
"""What the status line adds to modes of which some are unstable: they are A's at the arm's
configuration now, which the paper lets be unstable on the way to the goal; in realtime the
relay delays take the arm through more such configurations than eq. 1 does."""


def mode_counts(classes):
    """The modes' classes counted, in the order they first come (the monitor's: real part
    descending): ``'22 marginal-real, 2 stable-real'``; '-' for none."""
    counts = collections.Counter(classes)
    return ', '.join(f'{count} {kind}' for kind, count in counts.items()) or '-'


def status_line(snapshot, chain, n, elapsed, down, decision, origin=0):
    """The one-line status: ``elapsed`` wall s, the run time (sim time in lockstep, since the
    first state in realtime, whose stamps start at ``origin`` ns), distance, live joints, the
    modes counted by class, the load while the physics' reports say it is overloaded, and the
    verdict's state."""
    state, summary = snapshot.state, snapshot.summary
    if state is None:
        return f'[{elapsed:5.1f} s] waiting for /joint_states ...'
    distance = float(np.linalg.norm(chain.effector(state.theta) - snapshot.goal))
    classes = snapshot.analysis.classes if snapshot.analysis else ()
    t = seconds(state.t - origin)
    text = (f'[{elapsed:5.1f} s] t={t:7.2f} s  distance {distance:9.4f} mm  '
            f'live {summary.get("live", "?")}/{n}  locked {summary.get("locked", "?")}  '
            f'modes: {mode_counts(classes)}')
    if any(kind.startswith('unstable') for kind in classes):
        text += ' ' + UNSTABLE_ON_THE_WAY
    text += load_text(snapshot)
    if summary.get('reachable') == 'False':
        settled = ', settled' if summary.get('settled') == 'True' else ''
        text += f'  UNREACHABLE{settled}'
    if down:
        text += '  down: ' + ','.join(down)
    if snapshot.inactive:
        text += '  inactive: ' + ','.join(f'module_{k}' for k in snapshot.inactive)
    if decision.pending:
        text += '  pending: ' + '; '.join(decision.pending)
    return text


def load_text(snapshot):
    """The status line's load: the physics' figures while its reports say it is overloaded;
    once they stop coming (it is down or stalled), that they are old, without them."""
    physics = snapshot.physics or {}
    if not physics.get('message', '').startswith('overloaded'):
        return ''
    if snapshot.load() is None:
        return (f'  overloaded at the last physics report, {seconds(snapshot.physics_age):.0f} s '
                'ago (none since)')
    late = [m for m in physics.get('late', '').split(',') if m]
    return (f'  OVERLOADED: states {float(physics["state_rate_hz"]):.1f}/'
            f'{physics["target_rate_hz"]} Hz, answered '
            f'{100 * float(physics["answered"]):.0f} %, late {len(late)}')


def show(text):
    if sys.stderr.isatty():
        print('\r' + text + '\x1b[K', end='', file=sys.stderr, flush=True)
    else:
        print(text, file=sys.stderr, flush=True)


def summary_lines(launcher, observer, code, result):
    """The summary printed at the end of a run."""
    c, chain = launcher.config, launcher.chain
    snapshot = observer.latest()
    law = params.law_of(c)
    arm = plural(c.n_modules, 'module' if c.dof_per_module == 1 else 'spatial module')
    lines = [f'mdc-launch: {result} ({c.mode}, {arm}, law {law.describe()}, exit code {code})']
    headline = result
    if snapshot.state is not None:
        state, analysis = snapshot.state, snapshot.analysis
        summary, goal = snapshot.summary, snapshot.goal
        seen = observer.states_seen
        if observer.reached is not None:  # report the state that reached the goal
            state, seen = observer.reached
            analysis = observer.reached_analysis or analysis
        distance = float(np.linalg.norm(chain.effector(state.theta) - goal))
        lockstep = c.mode == Mode.LOCKSTEP
        steps = round(seconds(state.t) / c.dt) if lockstep else seen - 1
        t = seconds(state.t - observer.t0())
        clock = 'sim time' if lockstep else 'wall time since the first state'
        headline = f'{result} at t = {t:.2f} s ({steps} steps)'
        lines += [
            f'  goal {point_text(goal)} mm, distance {distance:.6g} mm '
            f'(tolerance {c.goal_tolerance:g})',
            f'  steps {steps}, t = {t:.3f} s ({clock}); {observer.states_seen} states seen',
            f'  final angles {angles_text(state.theta, 4)}',
        ]
        lines.append(eigenvalue_line(analysis, summary))
        if summary:
            lines.append(f'  locked joints: {summary.get("locked")}; max |1 + gain dt '
                         f'lambda| = {summary.get("max_multiplier", "-")}')
            if summary.get('reachable') == 'False':
                lines.append(f'  goal unreachable: {summary.get("message")}; settled: '
                             f'{summary.get("settled")}')
    if observer.load.text():
        lines.append(observer.load.text())
    if contact_line(snapshot.physics):
        lines.append(contact_line(snapshot.physics))
    lines += launcher.fault_lines(observer)
    lines += lifecycle_lines(observer)
    lines.append(rates_line(observer, c.n_modules, launcher.dead_since(observer)))
    if c.mode == Mode.REALTIME and observer.latencies:
        latencies = np.array(observer.latencies)  # ns
        lines.append('  state -> command latency: median '
                     f'{1e3 * seconds(np.median(latencies)):.2f} ms, '
                     f'p95 {1e3 * seconds(np.percentile(latencies, 95)):.2f} ms')
    args = launcher.args
    if args.record is not None:
        rows = write_csv(args.record, observer, chain)
        lines.append(f'  recorded {plural(rows, "sample")} to {args.record}')
    if args.plot is not None:
        title = (f'MDC, {arm} ({c.mode}), gain {c.gain:g}, dt {c.dt:g} s, '
                 f'goal {point_text(snapshot.goal)} mm: {headline}')
        write_plot(args.plot, observer, chain, title, launcher.events(observer),
                   obstacles_of(getattr(c, 'obstacles', None)))
        lines.append(f'  plot: {args.plot}')
    return lines


def contact_line(report):
    """The summary's line on the obstacles from the physics' latest report (``report``, its
    values; sent at once after each contact, so it has every one), or '' (no obstacle, no
    report)."""
    if not report or report.get('min_clearance_mm', 'none') == 'none':
        return ''
    text = contact_text(int(report.get('contacts', 0)), report.get('first_contact', ''),
                        float(report['min_clearance_mm']))
    return f'  {text}' if text else ''


def eigenvalue_line(analysis, summary):
    """The final eigenvalues: those of the free joints' A (the monitor leaves the braked ones
    out), named so when some are locked; none when every joint is."""
    locked = summary.get('locked', 'none')
    if analysis is None:
        return '  final eigenvalues: none, the monitor analysed no state'
    if not len(analysis.eigenvalues):
        if summary.get('live') == '0':
            return f'  final eigenvalues: none, every joint is locked ({locked})'
        return f'  final eigenvalues: none, the monitor found no modes ({summary.get("message")})'
    free = '' if locked == 'none' else f' of the free joints ({locked} locked)'
    return (f'  final eigenvalues (1/s){free}: '
            f'{format_eigs(analysis.eigenvalues, analysis.classes)}')


def rates_line(observer, n, dead_since):
    """The achieved rates: ``/joint_states``, and the answers of the modules the observer reads
    (all of them, or which ones it samples), each over the time it was alive; ``dead_since``
    maps a module that ended for good to the run time its end was seen (ns)."""
    with observer.lock:
        rates = {k: r.hz() for k, r in observer.answer_rates.items()}
        state_hz = observer.state_rate.hz()
    which = ('of the one module, over the time it was' if n == 1 else
             f'of all {n} modules, each over the time it was' if len(rates) == n else
             f'of {len(rates)} of the {n} modules (the launcher reads only these, to spare its '
             'CPU), each over the time it was')
    each = ', '.join(f'module_{k} {hz:.1f}' + died(dead_since, k) for k, hz in rates.items())
    return (f'  rates: /joint_states {state_hz:.1f} Hz; module answers {which} alive (Hz): '
            f'{each}')


def died(dead_since, k):
    """`` (dead since t=...)`` of module k if it ended for good (``dead_since``: k -> run time
    ns, None before the first state), else ''."""
    if k not in dead_since:
        return ''
    t = dead_since[k]
    return ' (dead since before the first state)' if t is None else \
        f' (dead since t={seconds(t):.3f} s)'


def lifecycle_lines(observer):
    """The modules the lifecycle took out and put back (``ros2 lifecycle set``): not faults."""
    with observer.lock:
        changes = list(observer.lifecycle)
    if not changes:
        return []
    origin = observer.t0()
    said = ', '.join(f'module_{k} {state}' + ('' if key is None else
                                              f' at t={seconds(key - origin):.3f} s')
                     for k, state, key in changes)
    return [f'  lifecycle (not faults): {said}']


def write_csv(path, observer, chain):
    """t, theta_1..n, x, y and the eigenvalues of every recorded state; returns the row count.
    The spatial arm's columns are theta_1_yaw, theta_1_pitch, .., and x, y, z."""
    import csv

    path.parent.mkdir(parents=True, exist_ok=True)
    rows = observer.record.rows()
    m = max((len(a.eigenvalues) for _, a in rows if a is not None), default=0)
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        joints = [name.replace('joint_', 'theta_', 1) for name in observer.names]
        writer.writerow(['t', *joints, *'xyz'[:chain.dim],
                         *(f'eig_{part}_{k}' for k in range(1, m + 1) for part in ('re', 'im'))])
        for state, analysis in rows:
            eigs = analysis.eigenvalues if analysis is not None else ()
            cells = [repr(float(v)) for e in eigs for v in (e.real, e.imag)]
            cells += [''] * (2 * m - len(cells))
            writer.writerow([repr(seconds(state.t - observer.t0())),
                             *(repr(float(v)) for v in state.theta),
                             *(repr(float(v)) for v in chain.effector(state.theta)), *cells])
    return len(rows)


EVENT_STYLES = {'end': ('tab:red', '--', 'process ended'),
                'restart': ('tab:green', '-.', 'process restarted'),
                'brake': ('tab:orange', ':', 'joint braked')}
"""How the run plot marks an event on its time axes: colour, line style, legend entry."""


GHOSTS = 12
"""How many times the run plot draws the arm on its way when there are obstacles."""


def write_plot(path, observer, chain, title, events=(), obstacles=None):
    """A PNG of the run (``run_figure``) at ``path``; nothing when no state was recorded."""
    rows = observer.record.rows()
    if not rows:
        return
    fig = run_figure(rows, observer.t0(), observer.latest().goal, chain, title, events,
                     obstacles)
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_figure(rows, origin, goal, chain, title, events=(), obstacles=None):
    """The run's figure: the effector's path, the joint angles and the eigenvalues of A over
    the run time (the recorded ``rows`` of states and analyses, stamps from ``origin`` ns), the
    ``events`` (run time ns, kind of ``EVENT_STYLES``, what) marked on both time axes; the
    eigenvalues' legend names the modes there are at the end only. With ``obstacles`` (K, 3
    circles, the planar arm) the path panel draws them and the arm on its way, ``GHOSTS``
    times, evenly spaced along the effector's path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = seconds(np.array([s.t for s, _ in rows]) - origin)
    theta = np.array([s.theta for s, _ in rows])
    effector = chain.effector(theta)
    fig, (ax_path, ax_angle, ax_eig) = plt.subplots(1, 3, figsize=(16, 5.2))
    if chain.dim == 3:  # the spatial arm: the path in 3-D
        ax_path.remove()
        ax_path = fig.add_subplot(1, 3, 1, projection='3d')
    if obstacles is not None and len(obstacles) and chain.dim == 2:
        for k, (x, y, r) in enumerate(obstacles):
            ax_path.add_patch(plt.Circle((x, y), r, color='tab:red', alpha=0.35,
                                         label='obstacle' if k == 0 else None))
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(effector, axis=0),
                                                                    axis=-1))])
        rows_at = np.searchsorted(travelled, np.linspace(0.0, travelled[-1], GHOSTS))
        for k, row in enumerate(np.minimum(rows_at, len(theta) - 1)):
            ax_path.plot(*chain.points(theta[row]).T, color='grey', alpha=0.4, lw=1,
                         label='arm on its way' if k == 0 else None)
    for row, style, label in ((0, ':', 'arm at start'), (-1, '-', 'arm at end')):
        pts = chain.points(theta[row])
        ax_path.plot(*pts.T, style, color='grey', marker='o', ms=4, label=label)
    ax_path.plot(*effector.T, color='tab:blue', lw=2, label='effector path')
    ax_path.plot(*np.reshape(goal, (-1, 1)), marker='*', ms=16, color='tab:green', ls='none',
                 label='goal')
    ax_path.set(xlabel='x (mm)', ylabel='y (mm)', title='End-effector path')
    if chain.dim == 3:
        ax_path.set(zlabel='z (mm)')
    ax_path.set_aspect('equal', adjustable='datalim')
    ax_path.grid(alpha=0.3)
    ax_path.legend(loc='best', fontsize=8)
    for i in range(chain.joints):
        label = (rf'$\theta_{{{i + 1}}}$' if chain.dim == 2 else
                 rf'$\theta_{{{i // 2 + 1}}}$ {("yaw", "pitch")[i % 2]}')
        ax_angle.plot(t, np.degrees(theta[:, i]), label=label)
    ax_angle.set(xlabel='t (s)', ylabel='joint angle (deg)', title='Joint angles')
    analysed = [(s, a) for s, a in rows if a is not None]
    if analysed:
        m = max(len(a.eigenvalues) for _, a in analysed)
        at_end = len(analysed[-1][1].eigenvalues)  # the modes that exist at the end
        te = seconds(np.array([s.t for s, _ in analysed]) - origin)
        values = np.full((len(analysed), m), np.nan + 0j)
        for row, (_, a) in enumerate(analysed):
            values[row, :len(a.eigenvalues)] = a.eigenvalues
        for k in range(m):
            named = k < at_end
            line, = ax_eig.plot(te, values[:, k].real,
                                label=rf'Re $\lambda_{{{k + 1}}}$' if named else '_gone')
            if np.nanmax(np.abs(values[:, k].imag)) > 1e-9:
                ax_eig.plot(te, values[:, k].imag, ls=':', color=line.get_color(),
                            label=rf'Im $\lambda_{{{k + 1}}}$' if named else '_gone')
    ax_eig.axhline(0.0, color='black', lw=0.8)
    ax_eig.set(xlabel='t (s)', ylabel='eigenvalue of A (1/s)',
               title='Eigenvalues of A (rows sorted by Re, descending)')
    together = {}  # (time, kind) -> what: events at one time are one mark
    for at, kind, what in events:
        together.setdefault((at, kind), []).append(what)
    for ax in (ax_angle, ax_eig):
        marked = set()
        for (at, kind), what in together.items():
            color, style, label = EVENT_STYLES[kind]
            ax.axvline(seconds(at), color=color, ls=style, lw=1.2,
                       label='_' + label if kind in marked else label)
            marked.add(kind)
            if ax is ax_angle:
                ax.annotate('; '.join(what), (seconds(at), 1.0), rotation=90, va='top',
                            xycoords=('data', 'axes fraction'), ha='right', fontsize=7,
                            color=color)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc='best', fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
