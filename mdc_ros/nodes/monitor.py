"""Monitor node ``/mdc/monitor``: A, its eigenvalues and eigenvectors, online.

For every joint state it computes the modes of the live modules' system matrix (braked joints,
heard on ``/mdc/braked``, are removed: the reduced system) with ``core.modes`` and publishes
(under a ``law`` other than the paper's ``p``, the modes of that law's augmented matrix,
``core.laws.law_matrix``: for ``pi`` and ``pid`` one row per mode of the angles and the modules'
states, 2n and 3n rows, eigenvectors over the angles then the states; the summary names the law)

- ``/mdc/eigs`` (std_msgs/Float64MultiArray): one row per mode, columns ``re, im`` (1/s), layout
  dims labelled ``mode`` and ``re_im``. Rows are sorted by real part descending (least stable
  first), ties by imaginary part descending: ``core.sort_order``.
- ``/mdc/stability`` (diagnostic_msgs/DiagnosticArray, stamped with the state it analysed): a
  summary status ``mdc: stability`` (distance to goal, goal reached, locked and live joints,
  the sampled-loop view max |1 + gain dt lambda| over the non-marginal modes) and one status
  ``mdc: mode k`` per row of ``/mdc/eigs`` (re, im, class, moves_effector, effector_motion,
  |multiplier| and the unit eigenvector over all n joints, zero on braked ones).

It warns once each time the sampled-loop multiplier reaches 1, and marks the summary WARN then.

The spatial arm (``dof_per_module`` 2, docs/spatial.md): the modes of ``core.spatial``'s 2n x 2n
A, 2n rows on ``/mdc/eigs`` and eigenvectors over ``joint_1_yaw, joint_1_pitch, ..``; a braked
module removes both of its joints; ``reachable`` is the reach sphere.

Relay delay (neighbour topology, realtime). Each module reports on ``/diagnostics`` how old its
information is when it commands (p50, ms): the age of the oldest part of its view, which crossed
``m_i = max(i - 1, n - i)`` hops. The monitor turns that into a hop latency per module, ``h_i =
age_i / m_i``, and into the per-entry delays of the hop model, ``d_ij = floor(|i - j| h_i /
dt)`` periods (its own angle is fresh), and analyses the delayed sampled loop as well
(``core.delay.entry_delayed_radius`` of the live modules' A, the marginal modes left out). The
summary gives ``delays`` (each module's oldest, ``floor(age_i / dt)``) and
``delayed_multiplier``; when the delays alone take the loop out of the unit circle (by more than
``DELAY_MARGIN``, while the undelayed multiplier is below 1) it warns once and marks the summary
WARN: the run may oscillate instead of converging, because information crosses the chain too
slowly for this gain (docs/topology.md compares the models with runs). That model is the
planar proportional law's; under another law, and for the spatial arm, the delayed loop is not
analysed.

Rate. In lockstep every state is analysed (the launcher records the modes of every step), read
with a deep queue (``qos.EVERY_SAMPLE``) so that none is lost while the monitor lags the loop. The
state callback only queues the state (with the goal and braked joints it arrived under); a thread
of the monitor's own analyses what has queued as one batch (``core.modes_batch``: A, eig and J
for the whole batch in one numpy call each, the same modes bit for bit) and publishes each
state's messages in order. One state alone is analysed at once; a batch forms only while the
monitor is busy, so it costs no latency when the monitor keeps up. In
realtime the monitor analyses the newest state at most ``analysis_rate`` times a second (20 Hz
by default; 0 analyses every state), less often when one analysis costs more than ``BUDGET``
(a tenth of a core) allows, and reads the states keep-last-1: the analysis and its
messages cost far more than a module's answer (a DiagnosticArray of n + 1 statuses), and on two
cores an analysis of every state at 100 Hz took the CPU the modules needed at n = 24.

Degradation. The summary also says whether the goal is still reachable with the braked joints
held (``reachable``, from ``core.reach``: the annulus the live joints can still cover) and whether
the arm has ``settled`` (no live joint's law speed above ``SETTLED_SPEED``, under ``pi`` and
``pid`` the speed with the modules' states at zero: the monitor does not see them; never with every
joint braked, which is a fault state and says so: ``every joint braked``). An unreachable
goal turns the summary WARN with a message starting ``unreachable``, logged once per goal and set
of braked joints; so is the moment the arm settles short of it.
"""

import collections
import math
import re
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ..core import entry_delayed_radius, goal_reached, mdc_error, modes_batch, settled, spatial
from ..core.laws import law_field
from ..core.modes import reduced_matrix
from ..core.reach import joints_at, workspace
from ..core.spatial import spatial_error
from ..interface import params, topics
from . import qos
from .common import goal_of, point_text, theta_by_name
from .executors import ends_quietly_at_shutdown, run_nodes
from .params import declare, follow

DELAY_CLEAR = 4
"""Stable delayed analyses in a row that end a relay-delay warning episode (2 s)."""
DELAY_MARGIN = 1e-3
"""The delayed multiplier must exceed 1 by this much for a relay-delay warning."""
DELAY_PERIOD = 0.5
"""s between two analyses of the delayed loop (the ages change slowly; an analysis at n = 24
with delays of a few periods is an eigenproblem of size 100 or more), at least."""
BUDGET = 0.1
"""Realtime: the share of a core the monitor's analyses may take, each kind (the analysis of a
state, the delayed loop's): after one that took c s of CPU, the next waits at least c / BUDGET.
At n = 64 one analysis takes 4.4 ms and at n = 121 15 ms (in-process), so 20 a second would be
9 % and 30 % of a core, taken from the modules on a small machine."""
SETTLED_SPEED = 0.01
"""rad/s (0.6 deg/s): when no live joint is commanded faster, the arm has settled."""


def eigs_message(eigenvalues):
    """Float64MultiArray of (m,) complex eigenvalues: m rows ``re, im``, labelled dims."""
    m = len(eigenvalues)
    layout = MultiArrayLayout(dim=[
        MultiArrayDimension(label='mode', size=m, stride=2 * m),
        MultiArrayDimension(label='re_im', size=2, stride=2),
    ])
    data = np.column_stack([np.real(eigenvalues), np.imag(eigenvalues)]).reshape(-1)
    return Float64MultiArray(layout=layout, data=data.tolist())


def eigs_from_message(msg):
    """The (m,) complex eigenvalues of an ``/mdc/eigs`` message."""
    rows = np.asarray(msg.data, dtype=float).reshape(-1, 2)
    return rows[:, 0] + 1j * rows[:, 1]


def format_vectors(vectors):
    """Each column of (n, m) unit eigenvectors as text, ``[0.577, -0.577, ...]`` (complex when
    a column is: any |imaginary part| above 1e-8)."""
    real = (np.abs(vectors.imag) <= 1e-8).all(axis=0).tolist()
    texts = []
    for is_real, column in zip(real, vectors.T.tolist(), strict=True):  # Python complex
        if is_real:
            texts.append('[' + ', '.join([f'{v.real:.6g}' for v in column]) + ']')
        else:
            texts.append('[' + ', '.join([f'{v.real:.6g}{v.imag:+.6g}j' for v in column]) + ']')
    return texts


def _values(pairs):
    return [KeyValue(key=k, value=str(v)) for k, v in pairs.items()]


class MonitorNode(Node):
    """Online eigen-analysis of the running chain."""

    def __init__(self):
        super().__init__('monitor')
        self.config = declare(self, params.MONITOR, params.MONITOR_DYNAMIC)
        self.chain = params.chain_of(self.config)
        self.spatial = self.config.dof_per_module == 2  # core.spatial's A, 2n joints
        self.law = params.law_of(self.config)  # the modules' law: its augmented matrix
        self.names = topics.joint_names(self.chain.n, self.config.dof_per_module)
        self.goal = None
        self.locked = ()
        self.sampled_warned = False
        self.skipped = set()
        self.period = self.analysis_period()
        self.analysed = None  # monotonic time of the last analysis (realtime)
        self.cost = 0.0  # CPU s of the last analysis (realtime: BUDGET)
        self.delay_cost = 0.0  # CPU s of the last delayed-loop analysis
        self.eigs_pub = self.create_publisher(Float64MultiArray, topics.EIGS_TOPIC,
                                              qos.EVERY_SAMPLE)
        self.stability_pub = self.create_publisher(
            DiagnosticArray, topics.STABILITY_TOPIC, qos.EVERY_SAMPLE
        )
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state,
                                 qos.state_reader(self.config.mode))
        self.create_subscription(PointStamped, topics.CURRENT_GOAL_TOPIC, self.on_goal,
                                 qos.LATCHED)
        self.create_subscription(JointState, topics.BRAKED_TOPIC, self.on_braked, qos.LATCHED)
        self.ages = np.zeros(self.chain.n)  # s, the modules' reported information ages
        # the gain each module commands with (realtime: it bounds its own by the age of its
        # view, delay_margin) and the state period it sees, as it reports them; NaN: unknown
        self.gains = np.full(self.chain.n, np.nan)
        self.periods = np.full(self.chain.n, np.nan)
        self.delay_warned = False
        self.delay_stable = 0
        self.delay_analysed = -math.inf  # monotonic time of the last delayed analysis
        self.delay_level = DiagnosticStatus.OK
        if self.config.mode == 'realtime':
            self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                     self.on_diagnostics, qos.TOOLS_DEFAULT)
        self.workspaces = {}  # (locked, their angles) -> Workspace
        self.queued = collections.deque()  # lockstep: states waiting for the analysis thread
        self.wake = threading.Condition()
        self.closed = False
        self.analyser = None
        if self.config.mode == 'lockstep':
            self.analyser = threading.Thread(target=self.analyse_queued, name='analysis',
                                             daemon=True)
            self.analyser.start()

        follow(self, self.config, self.on_parameters)

    def analysis_period(self):
        rate = self.config.analysis_rate
        return 1.0 / rate if rate > 0.0 and self.config.mode == 'realtime' else 0.0

    def on_parameters(self, changed):
        """``ros2 param set``: gain, goal_tolerance and the tolerances are read at each analysis
        (set the gain here when you set it on the modules: it is the monitor's model of them)."""
        if 'analysis_rate' in changed:
            self.period = self.analysis_period()

    def on_diagnostics(self, msg):
        """A module's information age (neighbour topology) as its delay in periods."""
        for status in msg.status:
            match = re.fullmatch(r'mdc/module_(\d+)', status.name)
            if not match or not 1 <= int(match[1]) <= self.chain.n:
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                age = 1e-3 * max(float(values['goal_age_p50_ms']),
                                 float(values['effector_age_p50_ms']))
            except (KeyError, ValueError):
                continue
            if math.isfinite(age) and age >= 0.0:
                self.ages[int(match[1]) - 1] = age
            for key, into, scale in (('gain_in_use', self.gains, 1.0),
                                     ('state_period_ms', self.periods, 1e-3)):
                try:
                    value = scale * float(values[key])
                except (KeyError, ValueError):
                    continue
                if math.isfinite(value) and value > 0.0:
                    into[int(match[1]) - 1] = value

    def on_goal(self, msg):
        goal, reason = goal_of(msg, self.chain)
        if goal is None:
            self.get_logger().error(f'goal refused: {reason}')
        else:
            self.goal = goal

    def on_braked(self, msg):
        """The braked modules (0-based; a spatial module is braked with both joints)."""
        dof = self.config.dof_per_module
        self.locked = tuple(sorted({self.names.index(name) // dof for name in msg.name
                                    if name in self.names}))

    @ends_quietly_at_shutdown
    def on_state(self, msg):
        if self.period:  # realtime: at most analysis_rate analyses per second, of the newest
            now = time.monotonic()
            wait = max(self.period, self.cost / BUDGET)
            if self.analysed is not None and now - self.analysed < wait:
                return
            self.analysed = now
        theta, reason = theta_by_name(msg, self.names)
        if theta is None or self.goal is None:
            reason = reason or 'no goal yet'
            if reason not in self.skipped:
                self.skipped.add(reason)
                self.get_logger().warn(f'no analysis: {reason}')
            return
        item = (msg.header, theta, self.goal, self.locked)
        if self.analyser is None:
            started = time.thread_time()
            self.analyse([item])
            self.cost = time.thread_time() - started
            return
        with self.wake:
            self.queued.append(item)
            self.wake.notify()

    def analyse_queued(self):
        """The lockstep analysis thread: every state queued since its last batch, as one."""
        while True:
            with self.wake:
                self.wake.wait_for(lambda: self.queued or self.closed)
                if self.closed:
                    return
                batch = list(self.queued)
                self.queued.clear()
            try:
                self.analyse(batch)
            except Exception as error:
                if not self.context.ok():  # shut down under a publish: the end
                    return
                # a bug: said, and the next states are analysed (a dead thread would leave the
                # launcher without summaries)
                self.get_logger().error(f'analysis of {len(batch)} states failed: {error!r}')

    def destroy_node(self):
        with self.wake:
            self.closed = True
            self.wake.notify()
        if self.analyser is not None:
            self.analyser.join(timeout=2.0)
        super().destroy_node()

    def analyse(self, items):
        """Analyse ``[(header, theta, goal, locked)]`` in order, batched by goal and braked
        joints, and publish each state's messages."""
        k = 0
        while k < len(items):
            goal, locked = items[k][2], items[k][3]
            end = k + 1
            while end < len(items) and items[end][3] == locked and np.array_equal(
                    items[end][2], goal):
                end += 1
            group = items[k:end]
            thetas = np.array([item[1] for item in group])
            c = self.config
            distances = np.linalg.norm(self.chain.effector(thetas) - goal, axis=-1)
            live = [j for j in range(self.chain.joints)
                    if j // c.dof_per_module not in locked]
            found = [None] * len(group)
            if self.spatial:
                speeds = c.gain * spatial_error(self.chain, thetas, goal)[:, live]
                if live:
                    found = spatial.modes_batch(self.chain, thetas, goal, c.gain, dt=c.dt,
                                                locked=locked, tol=c.classify_tol,
                                                motion_tol=c.motion_tol)
            else:
                if self.law.name == 'p':
                    speeds = c.gain * mdc_error(self.chain, thetas, goal)[:, live]
                else:  # the modules' states are theirs: the law's speed with them at zero
                    speeds = law_field(self.chain, thetas, goal, c.gain, self.law)[0][:, live]
                if live:
                    found = modes_batch(self.chain, thetas, goal, c.gain, dt=c.dt,
                                        locked=locked, tol=c.classify_tol,
                                        motion_tol=c.motion_tol, law=self.law)
            for (header, theta, _, _), distance, speed, m in zip(
                    group, distances.tolist(), speeds, found, strict=True):
                self.report(header, theta, goal, locked, distance,
                            bool(settled(speed, SETTLED_SPEED)), m)
            k = end

    def report(self, header, theta, goal, locked, distance, is_settled, m):
        """Publish the analysis of one state: ``m`` its Modes (None where A does not exist)."""
        header.frame_id = topics.BASE_FRAME
        c = self.config
        summary = dict(
            distance=f'{distance:.6g}',
            goal_reached=bool(goal_reached(distance, c.goal_tolerance)),
            locked=self.locked_names(locked) or 'none',
            live=self.chain.n - len(locked),
            gain_dt=f'{c.gain * c.dt:.6g}',
            law=self.law.describe(),
        )
        reach = self.reach_status(theta, goal, locked, distance, is_settled)
        summary.update(reachable=reach is None, settled=is_settled)
        if len(locked) == self.chain.n:
            self.publish_status(header, DiagnosticStatus.WARN, 'every joint braked', summary)
            return
        if m is None and self.spatial:
            reason = (f'A does not exist at q={theta.tolist()}: a module has no view (the goal '
                      'or the effector on its joint) or sees the goal exactly behind the effector')
            self.publish_status(header, DiagnosticStatus.ERROR, reason, summary)
            return
        if m is None:
            on_joint = joints_at(self.chain, theta, goal)
            if on_joint:
                reason = (f'goal on joint_{on_joint[0]}: module_{on_joint[0]} has no view and '
                          'holds; A does not exist here')
            else:
                reason = (f'A does not exist at theta={theta.tolist()}: the goal or the effector '
                          'lies on a joint')
            self.publish_status(header, DiagnosticStatus.ERROR, reason, summary)
            return
        self.eigs_pub.publish(eigs_message(m.eigenvalues))
        worst = m.max_multiplier
        # a mode A calls stable but the sampled loop does not: gain * dt is too large
        lost = bool(np.any((m.stability == 'stable') & (np.abs(m.multipliers) >= 1.0)))
        summary.update(max_multiplier=f'{worst:.9g}', sampled_stable=worst < 1.0,
                       lost_to_sampling=lost)
        if worst >= 1.0 and not self.sampled_warned:
            cause = (f'gain*dt = {c.gain * c.dt:g} is too large: a stable mode is lost to '
                     'sampling' if lost else 'a mode of A is unstable here (Re lambda > 0), '
                     'which the paper allows on the way to the goal')
            self.get_logger().warn(
                f'sampled loop: max |1 + gain dt lambda| = {worst:.9g} >= 1: {cause}'
            )
        self.sampled_warned = worst >= 1.0
        now = time.monotonic()
        # the delayed model (core.delay) is the proportional law's: other laws are not analysed
        delayed = self.law.name == 'p' and not self.spatial and bool(
            np.any(self.ages >= self.config.dt))
        if delayed and now - self.delay_analysed >= max(DELAY_PERIOD, self.delay_cost / BUDGET):
            self.delay_analysed = now
            started = time.thread_time()
            self.delay_level = self.delayed(theta, goal, locked, m, worst, summary)
            self.delay_cost = time.thread_time() - started
        elif not delayed:
            self.delay_level = DiagnosticStatus.OK
        level_delay = self.delay_level
        counts = ', '.join(f'{m.count(s)} {s}' for s in ('stable', 'marginal', 'unstable'))
        level = DiagnosticStatus.WARN if worst >= 1.0 else level_delay
        # per mode: numbers as Python lists and text made once (at n = 24 this loop was most of
        # the monitor's time)
        per_mode = [
            DiagnosticStatus(
                level=DiagnosticStatus.OK, name=f'mdc: mode {k + 1}', hardware_id='mdc',
                message=kind,
                values=_values({
                    're': f'{value.real:.9g}',
                    'im': f'{value.imag:.9g}',
                    'class': kind,
                    'moves_effector': moves,
                    'effector_motion': f'{motion:.6g}',
                    'multiplier_abs': f'{multiplier:.9g}',
                    'eigenvector': vector,
                }),
            )
            for k, (value, kind, moves, motion, multiplier, vector) in enumerate(zip(
                m.eigenvalues.tolist(), m.classes, m.moves_effector.tolist(),
                m.effector_motion.tolist(), np.abs(m.multipliers).tolist(),
                format_vectors(m.eigenvectors), strict=True,
            ))
        ]
        message = f'{counts}; distance {distance:.4g}'
        if reach is not None:
            level, message = DiagnosticStatus.WARN, f'{reach}; {message}'
        self.publish_status(header, level, message, summary, per_mode)

    def delayed(self, theta, goal, locked, m, worst, summary):
        """The delayed sampled loop with the modules' measured delays: into ``summary``; WARN
        (and a warning, once per episode) when the delays alone make it unstable."""
        c, n = self.config, self.chain.n
        a, live = reduced_matrix(self.chain, theta, goal, 1.0, locked)
        # each row with the gain its module commands with (the delay-aware law lowers it), at
        # the state period the modules see (backpressure lengthens it): dt there
        gains = np.where(np.isnan(self.gains), c.gain, self.gains)
        a = gains[live][:, None] * a
        dt = float(np.nanmedian(self.periods)) if np.any(np.isfinite(self.periods)) else c.dt
        index = np.arange(1, n + 1)
        hop = self.ages / np.maximum(np.maximum(index - 1, n - index), 1)  # s per hop
        entries = np.floor(np.abs(index[:, None] - index[None, :]) * hop[:, None] / dt
                           + 1e-9).astype(int)
        radius = entry_delayed_radius(a, entries[np.ix_(live, live)], dt,
                                      marginal=m.count('marginal'))
        delays = np.floor(self.ages / dt + 1e-9).astype(int)
        summary.update(delays=','.join(map(str, delays.tolist())),
                       delayed_multiplier=f'{radius:.9g}')
        # DELAY_MARGIN: off the goal the self-motions are not exactly marginal, and one left in
        # reads 1 + 1e-6 or so; a delay-driven oscillation measured 1.2 and more
        unstable = radius >= 1.0 + DELAY_MARGIN and worst < 1.0
        # once per episode: an episode ends after DELAY_CLEAR stable analyses in a row (near the
        # boundary the radius flickers around 1 from one analysis to the next)
        self.delay_stable = 0 if unstable else self.delay_stable + 1
        if unstable and not self.delay_warned:
            self.get_logger().warn(
                f"relay delay: with the modules' information ages (up to {delays.tolist()} "
                f"periods of {dt:.3g} s) the sampled loop's multiplier is {radius:.6g} >= 1 "
                f'(without delay {worst:.6g}): the arm may oscillate here; lower the gain '
                '(docs/topology.md) or run --topology global')
        self.delay_warned = unstable or (self.delay_warned and self.delay_stable < DELAY_CLEAR)
        return DiagnosticStatus.WARN if unstable else DiagnosticStatus.OK

    def locked_names(self, locked):
        """The joints of the ``locked`` modules, comma-separated."""
        dof = self.config.dof_per_module
        return ','.join(self.names[dof * k + d] for k in locked for d in range(dof))

    def reach_status(self, theta, goal, locked, distance, is_settled):
        """None when ``goal`` is reachable with the ``locked`` joints held, else why not.

        The spatial arm's test is the reach sphere, |goal| <= reach: its workspace with braked
        modules is not computed (docs/spatial.md)."""
        c = self.config
        names = self.locked_names(locked) or 'no joint'
        if self.spatial:
            if np.linalg.norm(goal) <= self.chain.reach + c.goal_tolerance:
                return None
            text = (f'unreachable: goal {point_text(goal)} outside the reach sphere '
                    f'(radius {self.chain.reach:g})')
        else:
            key = (locked, tuple(theta[list(locked)].tolist()))  # all the workspace depends on
            space = self.workspaces.get(key)
            if space is None:
                if len(self.workspaces) > 64:
                    self.workspaces.clear()
                space = self.workspaces[key] = workspace(self.chain, theta, locked)
            if space.contains(goal, c.goal_tolerance):
                return None
            text = (f'unreachable with {names} locked: goal {point_text(goal)} outside the '
                    f'{space.describe()}')
        key = ('unreachable', *goal, locked)
        if key not in self.skipped:
            self.skipped.add(key)
            self.get_logger().warn(text)
        if is_settled and key + ('settled',) not in self.skipped:
            self.skipped.add(key + ('settled',))
            self.get_logger().warn(f'settled {distance:.4g} from the unreachable goal '
                                   f'{point_text(goal)} with {names} locked')
        return text

    def publish_status(self, header, level, message, summary, per_mode=()):
        status = DiagnosticStatus(level=level, name='mdc: stability', hardware_id='mdc',
                                  message=message, values=_values(summary))
        self.stability_pub.publish(DiagnosticArray(header=header, status=[status, *per_mode]))


def main(args=None):
    run_nodes(lambda: [MonitorNode()], 'events', args, name='monitor')


if __name__ == '__main__':
    main()
