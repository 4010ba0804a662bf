"""The joint servos of the stand-in arm: a geared motor with a velocity loop per joint (numpy).

A module of a hyper-redundant arm drives its joint through a gearbox, and its own processor
closes a velocity loop around the motor, so that it tracks the velocity it is commanded within a
period or two whatever the chain beyond it carries. ``Servo`` is that, per joint ``j``:

- **Gearing.** The motor's rotor, seen through the gears, adds ``rotor_j = GEARING * carried_j``
  to the joint's inertia, where ``carried_j`` is the inertia joint ``j`` carries (the links and
  gimbals beyond it, the arm straight: ``urdf.carried_inertia``). Gearing sized to the load is
  what makes each joint nearly independent of the others' motion.
- **Velocity loop.** Motor torque ``tau_j = K_j (target_j - qdot_j)`` with
  ``K_j = (carried_j + rotor_j) / time_constant``: alone, the joint reaches its target with that
  time constant.
- **Torque limit.** ``|tau_j| <= max_acceleration * (carried_j + rotor_j)``: the motor can
  accelerate its own rotor and its load at ``max_acceleration``.
- **Brake.** A braked joint's target is the velocity that lands it on the angle it was braked at
  by the end of the step: the same motor holds the position (not a zero speed), within the same
  torque limit.

``accelerations`` integrates the arm's dynamics ``(M(q) + diag(rotor)) qddot + bias = tau``
over one engine step of ``h`` seconds with the loop implicit (backward Euler, stable for any
``h``), clamping saturated joints at their limit (an active set), and returns the joint
accelerations the engine must realise; the engine's own inverse dynamics turns them into
torques. docs/design-decisions.md ("The servo") has the measured tracking figures.
"""

import numpy as np

GEARING = 30.0
"""Reflected rotor inertia as a multiple of the inertia a joint carries (a reduction of the
order of 100:1, as in the harmonic drives of arm modules)."""
TIME_CONSTANT = 0.001
"""s, the velocity loop's time constant, default."""
MAX_ACCELERATION = 1000.0
"""rad/s^2, the acceleration a motor's torque limit gives its own rotor and load, default."""


class Servo:
    """The servos of ``carried.size`` joints.

    Parameters
    ----------
    carried : array_like, shape (joints,)
        The inertia each joint carries, kg m^2, each > 0 (``urdf.carried_inertia``).
    time_constant : float
        The velocity loop's time constant, s, > 0.
    max_acceleration : float
        rad/s^2, > 0: joint ``j``'s torque limit is this times ``carried_j + rotor_j``.

    Attributes
    ----------
    rotor, gain, limit : numpy.ndarray, shape (joints,)
        Reflected rotor inertia (kg m^2), loop gain (N m s/rad) and torque limit (N m).

    Examples
    --------
    One joint carrying 0.01 kg m^2, from rest, commanded 1 rad/s for 10 ms:

    >>> servo = Servo([0.01])
    >>> qddot, saturated = servo.accelerations(np.array([[0.01]]), np.zeros(1), np.zeros(1),
    ...                                        np.ones(1), 0.01)
    >>> round(float(qddot[0] * 0.01), 3), saturated.tolist()  # the speed after the step
    (0.909, [False])
    """

    def __init__(self, carried, time_constant=TIME_CONSTANT, max_acceleration=MAX_ACCELERATION):
        carried = np.asarray(carried, dtype=float)
        if carried.ndim != 1 or not np.all(np.isfinite(carried)) or np.any(carried <= 0.0):
            raise ValueError(f'carried inertia must be finite and > 0 kg m^2 per joint, got '
                             f'{carried.tolist()}')
        for name, value in (('servo time constant', time_constant),
                            ('max joint acceleration', max_acceleration)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        self.rotor = GEARING * carried
        total = carried + self.rotor
        self.gain = total / float(time_constant)
        self.limit = float(max_acceleration) * total

    def accelerations(self, mass_matrix, bias, qdot, target, h):
        """The joint accelerations over one step of ``h`` s, and which joints saturated.

        Parameters
        ----------
        mass_matrix : numpy.ndarray, shape (joints, joints)
            The arm's mass matrix M(q) without the rotors, kg m^2.
        bias : numpy.ndarray, shape (joints,)
            Coriolis, centrifugal and gravity torques at (q, qdot), N m.
        qdot : numpy.ndarray, shape (joints,)
            Joint velocities now, rad/s.
        target : numpy.ndarray, shape (joints,)
            The velocity each loop drives towards, rad/s.
        h : float
            The step, s.

        Returns
        -------
        qddot : numpy.ndarray, shape (joints,)
            rad/s^2, so that the velocity after the step is ``qdot + h * qddot``.
        saturated : numpy.ndarray of bool, shape (joints,)
            The joints whose motor is at its torque limit over the step.
        """
        inertia = mass_matrix + np.diag(self.rotor)
        momentum = inertia @ qdot - h * bias
        saturated = np.zeros(qdot.shape, dtype=bool)
        clamped = np.zeros(qdot.shape)  # the torque of each saturated joint
        while True:
            gain = np.where(saturated, 0.0, self.gain)
            after = np.linalg.solve(inertia + h * np.diag(gain),
                                    momentum + h * (gain * target + clamped))
            torque = self.gain * (target - after)
            over = ~saturated & (np.abs(torque) > self.limit)
            if not over.any():
                return (after - qdot) / h, saturated
            saturated |= over
            clamped = np.where(over, np.clip(torque, -self.limit, self.limit), clamped)
