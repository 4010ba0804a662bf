"""The module's law as a choice: the paper's proportional law, PI, PID, and the alignment boost.

No law needs a central controller, but they do not all need the same things. What module i
needs to know, and from whom (``NEEDS``; ``needs_text`` renders it; x: the law needs it):

    needs                                   from                               p  pi  pid  boost
    own angle theta_i                       its joint state                    x  x   x    x
    own link length l_i                     configuration                      x  x   x    x
    G_i, the goal from joint i              module i - 1 (module 1: the goal)  x  x   x    x
    E_(i+1), the effector from joint i + 1  module i + 1 (module n: none)      x  x   x    x
    view error e_i                          itself, from G_i and E_i           x  x   x    x
    v_i and w_i as vectors                  itself: G_i and E_i                -  -   -    x
    the gain r                              configuration                      x  x   x    x
    n, the number of modules                configuration                      -  -   -    x
    the reach, sum of l_k (boost's gate)    configuration                      -  -   -    x
    S, a sum over all n modules             alignment relay: T_(i+1), Z_i      -  -   -    x
    the law's own state                     itself (pi: z_i; pid: z_i, f_i)    -  x   x    -
    k_null: pose, M, b, F, T, w             null relay (docs/nullspace.md)     x  x   x    x

``G_i`` and ``E_i`` are the neighbour relay's vectors (``core.relay``): ``v_i = G_i`` and
``w_i = E_i`` in the frame of link i - 1. ``p``, ``pi`` and ``pid`` use only the bearing
difference of the two; ``boost`` uses them as vectors, and S is the one thing no module can
compute from its neighbourhood: it is a sum over every module. ``core.relay.alignment_relay``
carries it, a complex number and a count up the chain to module 1 and the total back down:
two more O(1) messages per module per state, and module i's S is (n - 1) + (i - 1) hops old
when it arrives, older than its view (docs/laws.md, "boost with a stale S", measures what
that costs). In the global topology a module reads every angle and sums S itself.

With the view error ``e_i`` of ``mdc_error`` and the gain ``r``:

- ``p``: ``theta_dot_i = r e_i``, the paper's law (eq. 6); no state.
- ``pi``: ``theta_dot_i = r (e_i + ki z_i)``, ``z_dot_i = e_i``; one state, the integral of the
  module's own error, clamped to ``|ki z_i| <= windup`` (anti-windup: without it the integral
  winds up far from the goal and, at the goal, keeps turning the joints in self-motion for
  ever, docs/laws.md).
- ``pid``: ``theta_dot_i = r (e_i + ki z_i + kd (e_i - f_i) / tau)``, ``z_dot_i = e_i``,
  ``f_dot_i = (e_i - f_i) / tau``: the derivative of the error through a first-order filter of
  time constant ``tau`` (``(e - f) / tau`` is ``de/dt`` filtered); two states.
- ``boost``: ``theta_dot_i = r (e_i + g(d) J_i^T (Q - I) (v_i - w_i) / |w_i|^2)``, no state.
  ``J_i = perp(w_i)`` is how joint i moves the effector and ``v_i - w_i`` the effector's error as
  module i sees it. Near the goal the proportional law moves the effector as
  ``e_dot = r n S (g - e)``, ``S = (1/n) sum_i u_i u_i^T`` with the unit vectors
  ``u_i = perp(w_i) / |w_i|``: S has the eigenvalues ``(1 +- |sum_i exp(2j alpha_i)| / n) / 2``,
  and where every joint sees the effector in nearly one direction the small one vanishes and the
  effector creeps (issue 15's misses). ``Q = U diag(max(1, floor / max(sigma_k, cap))) U^T``
  (``cap = BOOST_CAP_SIGMA``) lifts every eigenvalue of S below ``floor`` to ``floor`` (those
  below the cap by ``floor / cap``) and leaves the others alone. S's eigenvalues add up to 1,
  so ``sigma_min <= 0.5`` and with the tuned floor 0.5 the lift ``floor / sigma_min - 1`` (at
  most ``floor / cap - 1``) is positive everywhere but where ``sigma_min = 0.5`` exactly:
  within the gate ``boost`` is never ``p``. Nor is the lift small: at the goals ``boost`` reached
  from ``compare.problems`` (docs/laws.md, "boost with a stale S", k = 0) the median
  ``sigma_min`` was 0.0049 at n = 24, 0.0018 at n = 48 and 0.00014 at n = 121, below the cap, so
  the median lift is the cap's ``floor / cap - 1 = 49`` (the smallest, 0.54 at n = 24). The gate
  ``g(d)`` is 1 within ``near`` of the reach of the goal, falls linearly to 0 at twice that, and
  is 0 beyond: far from the goal the linear picture does not hold and the module runs the paper's
  law.

The linear laws are one per-module state-space filter from error to speed,
``s_dot = a s + b e``, ``theta_dot = c . s + d e`` (``Law.blocks``), so the closed loop of the
whole chain linearises to the augmented matrix of ``law_matrix``; ``boost``'s is a numerical
Jacobian of its field (analytic at the goal: ``boost_goal_matrix``).

The discrete runs take one explicit Euler step of every module's angle and state at once, as
eq. 1 does for ``p``: a sampled mode's multiplier is ``1 + dt lambda`` of the augmented matrix.
A module with no view (goal or effector on its joint) holds its joint and freezes its state.
"""

import enum
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ._checks import positive_scalar
from .kinematics import perp
from .law import _undefined, _views, check_goal, system_matrix, view_angle


class LawKind(enum.StrEnum):
    """The laws a module can run, and what each needs; ``p`` (the paper's) is the default."""

    P = 'p'
    PI = 'pi'
    PID = 'pid'
    BOOST = 'boost'

    @property
    def states(self):
        """Numbers of state each module keeps: 0, 1 (pi) or 2 (pid)."""
        return {LawKind.PI: 1, LawKind.PID: 2}.get(self, 0)

    @property
    def relays_alignment(self):
        """Whether its modules relay the alignment sum S (``core.relay``): ``boost``'s term."""
        return self is LawKind.BOOST

    @property
    def linear(self):
        """Whether its closed loop linearises to ``law_matrix`` (every law but ``boost``,
        whose term is a numerical Jacobian's)."""
        return self is not LawKind.BOOST


LAWS = tuple(kind.value for kind in LawKind)
"""The laws' names, in order."""

NEEDS = (
    ('own angle theta_i', 'its joint state', LAWS),
    ('own link length l_i', 'configuration', LAWS),
    ('G_i, the goal from joint i', 'module i - 1 (module 1: the goal)', LAWS),
    ('E_(i+1), the effector from joint i + 1', 'module i + 1 (module n: none)', LAWS),
    ('view error e_i', 'itself, from G_i and E_i', LAWS),
    ('v_i and w_i as vectors', 'itself: G_i and E_i', ('boost',)),
    ('the gain r', 'configuration', LAWS),
    ('n, the number of modules', 'configuration', ('boost',)),
    ("the reach, sum of l_k (boost's gate)", 'configuration', ('boost',)),
    ('S, a sum over all n modules', 'alignment relay: T_(i+1), Z_i', ('boost',)),
    ("the law's own state", 'itself (pi: z_i; pid: z_i, f_i)', ('pi', 'pid')),
    ('k_null: pose, M, b, F, T, w', 'null relay (docs/nullspace.md)', LAWS),
)
"""What module i needs to know, from whom, and which laws need it: ``(what, from, laws)``.
The alignment relay (``core.relay.alignment_relay``) brings ``T_(i+1)`` from module i + 1 and
``Z_i`` from module i - 1: two more O(1) messages per module per state."""


def needs_text():
    """``NEEDS`` as the plain-text table of the module docstring."""
    widths = (max(len(w) for w, _, _ in NEEDS), max(len(f) for _, f, _ in NEEDS))
    head = f'{"needs":<{widths[0]}}  {"from":<{widths[1]}}  ' + '  '.join(LAWS)
    rows = [f'{what:<{widths[0]}}  {source:<{widths[1]}}  ' + '  '.join(
        f'{"x" if law in laws else "-":<{len(law)}}' for law in LAWS).rstrip()
        for what, source, laws in NEEDS]
    return '\n'.join([head, *rows])


BOOST_CAP_SIGMA = 1e-2
"""``boost`` treats an eigenvalue of S below this as this: the largest lift is floor / 1e-2. On
the training problems of ``mdc-analysis laws`` (floor 0.5, near 0.1) a cap of 1e-3 let the
lift's own derivative (1 / sigma^2) put the sampled loop's worst multiplier at 7.0 on the way
(n = 24), 1e-2 at 1.19 with every run still reaching the goal, 5e-2 at 1.10 but 85 % reaching."""

JACOBIAN_STEP = 1e-6
"""Central-difference step of ``boost``'s numerical Jacobian, rad."""


@dataclass(frozen=True)
class Law:
    """A module law and its parameters (the defaults are the tuned ones, docs/laws.md).

    Attributes
    ----------
    name : LawKind ('p' | 'pi' | 'pid' | 'boost'; a name is taken as its kind)
    ki : float, 1/s, integral gain of ``pi`` and ``pid`` (relative to the gain r)
    windup : float, rad/s, ``pi`` and ``pid``: the integral term ``ki z`` is kept within
        +- this (anti-windup clamping of ``z``; inf: no clamp)
    kd : float, s, derivative gain of ``pid``
    tau : float, s, time constant of ``pid``'s derivative filter
    floor : float in (0, 0.5], ``boost``: the smallest eigenvalue of S it lets the loop see
    near : float > 0, ``boost``: the gate's distance to the goal, share of the reach
    """

    name: LawKind = LawKind.P
    ki: float = field(default=3.0, metadata={'laws': ('pi', 'pid'), 'unit': '1/s'})
    windup: float = field(default=1e-4, metadata={'laws': ('pi', 'pid'), 'unit': 'rad/s'})
    kd: float = field(default=0.002, metadata={'laws': ('pid',), 'unit': 's'})
    tau: float = field(default=0.1, metadata={'laws': ('pid',), 'unit': 's'})
    floor: float = field(default=0.5, metadata={'laws': ('boost',), 'unit': ''})
    near: float = field(default=0.1, metadata={'laws': ('boost',), 'unit': 'reach'})

    def __post_init__(self):
        if self.name not in LAWS:
            raise ValueError(f'law must be one of {", ".join(LAWS)}, got {self.name!r}')
        object.__setattr__(self, 'name', LawKind(self.name))
        for name in ('tau', 'near', 'floor'):
            positive_scalar(name, getattr(self, name))
        if not float(self.windup) > 0.0:  # inf: no clamp
            raise ValueError(f'windup must be a number > 0 (inf: no clamp), got '
                             f'{self.windup!r}')
        for name in ('ki', 'kd'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if self.floor > 0.5:
            raise ValueError(f'floor must be at most 0.5 (the eigenvalues of S add up to 1), '
                             f'got {self.floor!r}')

    @property
    def states(self):
        """Numbers of state each module keeps: 0, 1 (pi) or 2 (pid)."""
        return self.name.states

    def parameters(self):
        """``{name: value}`` of the parameters this law uses."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if self.name in f.metadata.get('laws', ())}

    def describe(self):
        """'pid (ki 3 1/s, windup 0.0001 rad/s, kd 0.002 s, tau 0.1 s)' and the like."""
        units = {f.name: f.metadata['unit'] for f in fields(self) if 'unit' in f.metadata}
        shown = ', '.join(f'{k} {v:g}{" " + units[k] if units[k] else ""}'
                          for k, v in self.parameters().items())
        return f'{self.name} ({shown})' if shown else self.name

    def advance(self, state, rates, dt):
        """The law state one Euler step on, ``state + dt * rates``, with the integral clamped
        to ``|ki z| <= windup``."""
        state = state + dt * rates
        if self.states and self.ki > 0.0 and np.isfinite(self.windup):
            bound = self.windup / self.ki
            state[..., 0] = np.clip(state[..., 0], -bound, bound)
        return state

    def blocks(self, gain=1.0):
        """The per-module filter ``(a (m, m), b (m,), c (m,), d)`` of a linear law with gain r:
        ``s_dot = a s + b e``, ``theta_dot = c . s + d e``."""
        r = positive_scalar('gain', gain)
        if self.name in (LawKind.P, LawKind.BOOST):
            return np.zeros((0, 0)), np.zeros(0), np.zeros(0), r
        if self.name is LawKind.PI:
            return np.zeros((1, 1)), np.ones(1), np.array([r * self.ki]), r
        k = self.kd / self.tau
        return (np.diag([0.0, -1.0 / self.tau]), np.array([1.0, 1.0 / self.tau]),
                np.array([r * self.ki, -r * k]), r * (1.0 + k))


def law_of(law=None, **parameters):
    """A ``Law`` from a ``Law``, a name or None (``p``), with ``parameters`` replaced."""
    if law is None:
        law = Law()
    elif isinstance(law, str):
        law = Law(law)
    elif not isinstance(law, Law):
        raise ValueError(f'law must be a Law or one of {", ".join(LAWS)}, got {law!r}')
    return replace(law, **parameters) if parameters else law


def initial_state(law, shape):
    """Zero law state of chains ``shape`` = (..., n): (..., n, m)."""
    return np.zeros((*shape, law_of(law).states))


def alignment(to_effector, defined=None):
    """The chain's alignment matrix ``S = (1/n) sum_i u_i u_i^T``, (..., 2, 2), from the views of
    the effector (..., n, 2); modules without a view (``defined`` False) add nothing."""
    norm = np.linalg.norm(to_effector, axis=-1, keepdims=True)
    with np.errstate(divide='ignore', invalid='ignore'):
        units = np.where(norm > 0.0, perp(to_effector) / norm, 0.0)
    if defined is not None:
        units = units * defined[..., None]
    return np.einsum('...ni,...nj->...ij', units, units) / to_effector.shape[-2]


def boost_matrix(s, floor):
    """``Q - I`` of the boost for alignment matrices ``s`` (..., 2, 2)."""
    sigma, vectors = np.linalg.eigh(s)
    lift = np.maximum(1.0, floor / np.maximum(sigma, BOOST_CAP_SIGMA)) - 1.0
    return np.einsum('...ij,...j,...kj->...ik', vectors, lift, vectors)


def gate(distance, reach, near):
    """The boost's gate: 1 within ``near * reach`` of the goal, 0 beyond twice that."""
    return np.clip(2.0 - np.asarray(distance) / (near * reach), 0.0, 1.0)


def view_velocity(law, gain, to_goal, to_effector, undefined, state, reach, error=None,
                  alignment_matrix=None):
    """Every module's law from its view: ``(theta_dot (..., n), state_dot (..., n, m))``.

    ``to_goal``, ``to_effector`` (..., n, 2) are the views ``v_i``, ``w_i`` (one frame for the
    chain), ``undefined`` (..., n) marks the modules without a view (they hold, their state
    stays), ``state`` (..., n, m) the law's state; ``error`` the view errors if already known.
    ``alignment_matrix`` is the S ``boost`` uses, in the views' frame: (..., 2, 2) one for the
    chain or (..., n, 2, 2) one per module (an S from elsewhere, a stale one); None: the
    chain's S of these views (``alignment``).
    """
    law = law_of(law)
    if error is None:
        error = view_angle(to_goal, to_effector)
    error = np.where(undefined, 0.0, error)
    defined = ~undefined
    a, b, c, d = law.blocks(gain)
    speed = d * error
    state_dot = np.zeros_like(state)
    if law.states:
        speed = speed + state @ c
        state_dot = (state @ a.T + error[..., None] * b) * defined[..., None]
    if law.name is LawKind.BOOST:
        s = alignment(to_effector, defined) if alignment_matrix is None else np.asarray(
            alignment_matrix, dtype=float)
        lift = boost_matrix(s, law.floor)
        residual = to_goal - to_effector  # g - e as each module sees it, (..., n, 2)
        share = gate(np.linalg.norm(residual, axis=-1), reach, law.near)
        per_module = lift.ndim == to_effector.ndim + 1
        push = np.einsum('...nij,...nj->...ni' if per_module else '...ij,...nj->...ni', lift,
                         residual) * share[..., None]
        with np.errstate(divide='ignore', invalid='ignore'):
            extra = (np.sum(perp(to_effector) * push, axis=-1)
                     / np.sum(to_effector**2, axis=-1))
        speed = speed + d * np.where(defined, extra, 0.0)
    return np.where(defined, speed, 0.0), state_dot


def law_field(chain, theta, goal, gain=1.0, law=None, state=None):
    """Joint speeds and state rates of the law at ``theta`` (..., n) with ``state`` (..., n, m)
    (zero if None): ``(theta_dot (..., n), state_dot (..., n, m))``. ``law='p'`` gives
    ``mdc_field``."""
    law = law_of(law)
    theta = chain.check_theta(theta)
    goal = check_goal(goal)
    if state is None:
        state = initial_state(law, theta.shape)
    _, to_goal, to_effector = _views(chain, theta, goal)
    undefined = _undefined(chain, to_goal, to_effector)
    return view_velocity(law, gain, to_goal, to_effector, undefined, state, chain.reach)


def _augment(a_theta, law, gain):
    """The augmented matrix of a linear law from the error Jacobian ``a_theta`` (..., n, n)."""
    a, b, c, d = law.blocks(gain)
    n, m = a_theta.shape[-1], law.states
    eye = np.eye(n)
    rows = [[d * a_theta] + [c[j] * np.broadcast_to(eye, a_theta.shape) for j in range(m)]]
    for j in range(m):
        rows.append([b[j] * a_theta]
                    + [a[j, k] * np.broadcast_to(eye, a_theta.shape) for k in range(m)])
    return np.concatenate([np.concatenate(row, axis=-1) for row in rows], axis=-2)


def numerical_matrix(chain, theta, goal, gain=1.0, law=None, step=JACOBIAN_STEP):
    """Central-difference Jacobian of ``law_field`` with respect to angles and state,
    (..., N, N) with N = n (1 + m), ordered as ``law_matrix``."""
    law = law_of(law)
    theta = chain.check_theta(theta)
    n, m = chain.n, law.states
    size = n * (1 + m)
    state = initial_state(law, theta.shape)
    columns = []
    for k in range(size):
        pushed = []
        for sign in (1.0, -1.0):
            t, s = theta.copy(), state.copy()
            if k < n:
                t[..., k] += sign * step
            else:
                s[..., (k - n) % n, (k - n) // n] += sign * step
            speed, rate = law_field(chain, t, goal, gain, law, s)
            pushed.append(np.concatenate([speed, np.swapaxes(rate, -1, -2).reshape(
                *speed.shape[:-1], n * m)], axis=-1))
        columns.append((pushed[0] - pushed[1]) / (2.0 * step))
    return np.stack(columns, axis=-1)


def law_matrix(chain, theta, goal, gain=1.0, law=None):
    """The closed loop's system matrix under ``law``, (..., N, N) with N = n (1 + m).

    The state is ordered ``[theta_1..theta_n, s_1 of every module, ..., s_m of every
    module]``. For a linear law, with ``M = system_matrix(..., gain=1)`` (the error's Jacobian)
    and the law's ``(a, b, c, d)``::

        [[d M,    c_1 I, ..., c_m I],
         [b_1 M,  a_11 I, ..., a_1m I],
         ...                         ]

    exact wherever A exists and no integral is at its clamp (the law is linear in error and
    state there, so the matrix does not depend on the state). ``p`` gives ``system_matrix``.
    ``boost`` has no state and its matrix is ``numerical_matrix`` (its lift and gate are
    piecewise smooth; at the goal it equals ``boost_goal_matrix``). Rows of modules without a
    view are NaN, as in ``system_matrix``.
    """
    law = law_of(law)
    if law.name is LawKind.BOOST:
        jac = numerical_matrix(chain, theta, goal, gain, law)
        _, to_goal, to_effector = _views(chain, chain.check_theta(theta), check_goal(goal))
        undefined = _undefined(chain, to_goal, to_effector)
        return np.where(undefined[..., :, None], np.nan, jac)
    return _augment(system_matrix(chain, theta, goal, 1.0), law, gain)


def boost_goal_matrix(chain, theta, goal, gain=1.0, law='boost'):
    """``boost``'s system matrix at a goal configuration, analytic: ``-r W^-1 J^T Q J``.

    At the goal ``v_i = w_i`` and the lift term's own derivatives multiply ``g - e = 0``, so
    only ``Q`` acting on the effector's motion is left; W = diag(|w_i|^2). Its non-zero
    eigenvalues are those of ``-r n S Q``, ``-r n max(sigma_k, floor)`` (``-r n sigma_k floor /
    BOOST_CAP_SIGMA`` below the cap): the small effector mode is lifted to ``-r n floor``, the
    other n - 2 stay marginal.
    """
    law = law_of(law)
    _, _, to_effector = _views(chain, chain.check_theta(theta), check_goal(goal))
    jac = chain.jacobian(theta)  # (..., 2, n)
    q = boost_matrix(alignment(to_effector), law.floor) + np.eye(2)
    weights = 1.0 / np.sum(to_effector**2, axis=-1)
    return -positive_scalar('gain', gain) * weights[..., :, None] * (
        np.swapaxes(jac, -1, -2) @ q @ jac)


def live_indices(n, states, live):
    """Indices of the live joints' angles and states in the augmented vector."""
    return np.concatenate([live + n * j for j in range(1 + states)])


def boost_term(chain, theta, goal, law, index):
    """Module ``index``'s (1-based) boost term at ``theta`` (n,): its ``theta_dot / r - e``,
    rad, from the whole chain (what a module of the global topology sees)."""
    law = law_of(law)
    theta = chain.check_theta(theta)
    _, to_goal, to_effector = _views(chain, theta, check_goal(goal))
    undefined = _undefined(chain, to_goal, to_effector)
    speed, _ = view_velocity(law, 1.0, to_goal, to_effector, undefined, np.zeros((chain.n, 0)),
                             chain.reach, error=np.zeros(chain.n))
    return float(speed[index - 1])


class ModuleLaw:
    """One module's law through time, for a node: view errors in, commands out.

    ``command(error, stamp, gain)`` answers the state stamped ``stamp`` (s). The law's state
    advances once per newer stamp, by the time since the last one (``dt`` times a whole number
    of periods when ``dt`` is given, as in lockstep; else the stamps' difference, at most
    ``max_step``), with the rates of the last state answered: the Euler step ``simulate``
    takes, so a lockstep run equals ``core.simulate(..., law=...)``. A stamp not newer than the
    last answers from the current state without advancing it. ``hold`` (no view) commands 0 and
    freezes the state for that step, as in the core.
    """

    def __init__(self, law, dt=None, max_step=np.inf):
        self.law = law_of(law)
        self.dt = None if dt is None else positive_scalar('dt', dt)
        self.max_step = float(max_step)
        self.states = self.law.states
        self.state = np.zeros(self.states)
        self.rates = np.zeros(self.states)
        self.stamp = None
        self.blocks = {}

    def elapsed(self, stamp):
        gap = stamp - self.stamp
        if self.dt is not None:
            return self.dt * max(round(gap / self.dt), 0)
        return min(max(gap, 0.0), self.max_step)

    def command(self, error, stamp, gain, extra=0.0, hold=False):
        """The speed command, rad/s, for the view ``error`` (rad) of the state at ``stamp``;
        ``extra`` is ``boost``'s term (``boost_term``)."""
        if not self.states:
            return 0.0 if hold else gain * (error + extra)
        newest = self.stamp is None or stamp > self.stamp
        if newest and self.stamp is not None:
            self.state = self.law.advance(self.state, self.rates, self.elapsed(stamp))
        if newest:
            self.stamp = stamp
        if gain not in self.blocks:
            self.blocks = {gain: self.law.blocks(gain)}
        a, b, c, d = self.blocks[gain]
        if hold:
            speed, rates = 0.0, np.zeros(self.states)
        else:
            speed = float(c @ self.state + d * error)
            rates = a @ self.state + b * error
        if newest:
            self.rates = rates
        return speed
