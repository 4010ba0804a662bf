"""The planar chain as a URDF: the one description the PyBullet world loads and RViz shows.

``chain_urdf(lengths)`` returns the URDF text. The command ``mdc-urdf`` writes it for the
chain a run would have (the parameter table's defaults, then ``--params-file``, then
``--modules``, ``--lengths``, ``--link-mass``, ``--length-scale``) on stdout or ``-o FILE``;
exit code 2 on a bad value, 1 when the file cannot be written (``docs/urdf.md``).

Frames. ``base_link`` is the base; link ``i`` (``link_1`` .. ``link_n``) turns about joint
``joint_i``, which sits at the tip of link ``i - 1`` (at the base for ``joint_1``): its origin is
``0 l_{i-1} 0`` in ``link_{i-1}``. Every link lies along its own +y, from its joint to its tip,
and a fixed frame ``link_<i>_tip`` marks the tip (the origin of joint ``i + 1`` with the axes of
link ``i``: the frames the neighbour relays are expressed in, ``protocol.neighbour.frame_before``);
``link_<n>_tip`` is the end effector.

Convention (the paper's). Every joint axis is ``0 0 -1``: a positive angle turns the arm
clockwise seen from +z, angles are measured from +y, the straight arm points along +y and
``x = sum l sin(phi)``, ``y = sum l cos(phi)`` (``core.kinematics``).

Units. SI, as URDF wants: the lengths are given in the chain unit (mm for the paper's arm) and
multiplied by ``length_scale`` (m per chain unit); masses in kg, inertias in kg m^2, joint
effort in N m, joint velocity in rad/s.

Joints. ``continuous``: URDF's revolute joint without position limits, because the paper's
joints turn without end. A ``revolute`` joint must have limits, and PyBullet enforces even
limits that are never reached with constraint rows that change its solver's numbers (the engine's
gap to eq. 1 went from 3.4e-5 to 1.4e-5 rad on the paper's arm), while ``continuous`` loads into
the very joint ``createMultiBody`` built before. Each joint's ``<limit>`` gives ``effort`` =
``max_joint_force`` and ``velocity`` = ``max_joint_speed``, for the tools that read them
(PyBullet clamps by neither: the world gives its motors their force itself, and the physics node
clamps the commands); its ``<dynamics>`` says no damping or friction.

Links. Each link is a box (visual and collision alike) of length ``l_i`` along y and square
cross-section ``2 * WIDTH_SHARE * min(l)`` wide, centred half-way along the link; the colours
alternate between two materials. Its mass sits at its joint (where a module's motor is), with the
rotational inertia of the box about the box's own centre: the body the PyBullet world has always
simulated. A uniform box would put the mass half-way along; that makes the velocity motors trail
eq. 1 far more (max gap 2.8e-3 instead of 3.4e-5 rad, paper's arm, one substep), and PyBullet
3.2.7's ``URDF_MERGE_FIXED_LINKS``, which folds the tip frames into their links
(``mdc_ros.sim.world``), drops a link's inertial origin anyway. The tip frames carry an explicit
zero ``<inertial>``: PyBullet gives a link without one 1 kg, which the merge would add to the
link's mass.
"""

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .core import Chain

WIDTH_SHARE = 0.08
"""A link's half width, as a share of the shortest link."""
COLOURS = (('mdc_blue', (0.2, 0.4, 0.8, 1.0)), ('mdc_teal', (0.2, 0.9, 0.8, 1.0)))
"""The two materials the links alternate between, (name, rgba), link_1 the first."""


def _positive(name, value, unit, n=None):
    """``value`` as a float (``n`` None) or as ``n`` floats (one value for all, or ``n``), each
    finite and > 0, or a ValueError naming it."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = np.array(np.nan)
    expected = f'finite and > 0 {unit}' + ('' if n is None else f', one value or {n}')
    if array.ndim > (0 if n is None else 1) or (array.ndim == 1 and array.size != n) or not (
        np.all(np.isfinite(array)) and np.all(array > 0.0)
    ):
        raise ValueError(f'{name} must be {expected}, got {value!r}')
    return float(array) if n is None else np.broadcast_to(array, (n,)).copy()


def joint_names(n):
    """``joint_1`` .. ``joint_n``, base first: the chain's joints, as every node reads them."""
    return [f'joint_{i}' for i in range(1, int(n) + 1)]


def _text(*values):
    return ' '.join(repr(float(v)) for v in values)  # repr: every float exactly


def _box_inertia(mass, size):
    """The principal moments (ixx, iyy, izz), kg m^2, of a uniform solid box of ``size``
    (x, y, z) m about its centre."""
    sx, sy, sz = size
    return tuple(mass / 12.0 * (a**2 + b**2) for a, b in ((sy, sz), (sx, sz), (sx, sy)))


def _origin(parent, y=0.0):
    ET.SubElement(parent, 'origin', xyz=_text(0.0, y, 0.0), rpy=_text(0.0, 0.0, 0.0))


def _inertial(link, mass, moments):
    inertial = ET.SubElement(link, 'inertial')
    _origin(inertial)  # at the joint: see Links above
    ET.SubElement(inertial, 'mass', value=_text(mass))
    ixx, iyy, izz = moments
    ET.SubElement(inertial, 'inertia', ixx=_text(ixx), ixy='0', ixz='0', iyy=_text(iyy), iyz='0',
                  izz=_text(izz))


def _joint(robot, name, kind, parent, child, y):
    joint = ET.SubElement(robot, 'joint', name=name, type=kind)
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    _origin(joint, y)
    return joint


def chain_urdf(lengths, masses=0.1, length_scale=0.001, max_joint_speed=10.0,
               max_joint_force=10.0, name='mdc_chain'):
    """The URDF of the planar chain, as text.

    Parameters
    ----------
    lengths : sequence of float, shape (n,)
        Link lengths, chain unit (the paper: mm), each finite and > 0, n >= 1.
    masses : float or sequence of float, shape (n,)
        Link masses, kg (one for all, or one per link).
    length_scale : float
        Metres per chain unit (0.001 for mm).
    max_joint_speed : float
        Every joint's velocity limit, rad/s.
    max_joint_force : float
        Every joint's effort limit, N m.
    name : str
        The robot's name.

    Returns
    -------
    str
        The URDF document (links ``base_link``, ``link_1`` .. ``link_n`` and ``link_<i>_tip``;
        joints ``joint_1`` .. ``joint_n`` and ``link_<i>_tip_joint``), lengths in metres.

    Raises
    ------
    ValueError
        Naming the bad value: lengths or masses not finite and > 0, a wrong number of masses,
        a scale or limit not > 0, an empty name.

    Examples
    --------
    >>> robot = ET.fromstring(chain_urdf([100.0, 50.0]))
    >>> [j.get('name') for j in robot.iter('joint') if j.get('type') == 'continuous']
    ['joint_1', 'joint_2']
    >>> robot.find("joint[@name='joint_2']/origin").get('xyz')
    '0.0 0.1 0.0'
    >>> robot.find("joint[@name='link_2_tip_joint']/origin").get('xyz')
    '0.0 0.05 0.0'
    """
    chain = Chain(lengths)
    masses = _positive('link masses', masses, 'kg', chain.n)
    scale = _positive('length_scale', length_scale, 'm per chain unit')
    speed = _positive('max_joint_speed', max_joint_speed, 'rad/s')
    force = _positive('max_joint_force', max_joint_force, 'N m')
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f'the robot name must be a non-empty string, got {name!r}')
    metres = chain.lengths * scale
    if not np.all(np.isfinite(metres)) or np.any(metres <= 0.0):
        raise ValueError(f'link lengths times length_scale must be finite and > 0 m, got '
                         f'{metres.tolist()}')
    width = 2.0 * WIDTH_SHARE * float(metres.min())

    robot = ET.Element('robot', name=name)
    for material, rgba in COLOURS:
        ET.SubElement(ET.SubElement(robot, 'material', name=material), 'color',
                      rgba=_text(*rgba))
    ET.SubElement(robot, 'link', name='base_link')
    parent, before = 'base_link', 0.0
    for i, (joint_name, length, mass) in enumerate(
        zip(joint_names(chain.n), metres, masses, strict=True), start=1
    ):
        link = ET.SubElement(robot, 'link', name=f'link_{i}')
        size = (width, length, width)
        _inertial(link, mass, _box_inertia(mass, size))
        for kind in ('visual', 'collision'):
            shape = ET.SubElement(link, kind)
            _origin(shape, length / 2.0)
            ET.SubElement(ET.SubElement(shape, 'geometry'), 'box', size=_text(*size))
            if kind == 'visual':
                ET.SubElement(shape, 'material', name=COLOURS[(i - 1) % len(COLOURS)][0])
        joint = _joint(robot, joint_name, 'continuous', parent, f'link_{i}', before)
        ET.SubElement(joint, 'axis', xyz=_text(0.0, 0.0, -1.0))  # clockwise from +z positive
        ET.SubElement(joint, 'limit', effort=_text(force), velocity=_text(speed))
        ET.SubElement(joint, 'dynamics', damping='0', friction='0')
        _inertial(ET.SubElement(robot, 'link', name=f'link_{i}_tip'), 0.0, (0.0, 0.0, 0.0))
        _joint(robot, f'link_{i}_tip_joint', 'fixed', f'link_{i}', f'link_{i}_tip', length)
        parent, before = f'link_{i}', length
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


# the command ------------------------------------------------------------------------------------
def build_parser():
    parser = argparse.ArgumentParser(
        prog='mdc-urdf', description=__doc__.splitlines()[0],
        epilog='values: the parameter table defaults, then --params-file, then the options',
    )
    parser.add_argument('--modules', type=int, help='number of modules n (default 3)')
    parser.add_argument('--lengths', type=float, nargs='+',
                        help='link lengths, chain unit (mm; default 100 each)')
    parser.add_argument('--link-mass', type=float, help='mass of every link, kg (default 0.1)')
    parser.add_argument('--length-scale', type=float,
                        help='metres per chain unit (default 0.001)')
    parser.add_argument('--params-file', type=Path,
                        help='ROS parameter file (config/mdc.yaml), read as mdc-launch reads it')
    parser.add_argument('--name', default='mdc_chain', help='robot name (default mdc_chain)')
    parser.add_argument('-o', '--output', type=Path, help='write here (default stdout)')
    return parser


def main(argv=None):
    from .launch.config import read_params_file  # rclpy's: only the command needs them
    from .nodes import params

    args = build_parser().parse_args(argv)
    try:
        values = params.defaults()
        if args.params_file is not None:
            values.update(read_params_file(args.params_file))
        if args.modules is not None:
            values['n_modules'] = args.modules
            if args.lengths is None and len(values['lengths']) != args.modules:
                values['lengths'] = [float(values['lengths'][0])] * max(args.modules, 0)
        if args.lengths is not None:
            values['lengths'] = args.lengths
            if args.modules is None:
                values['n_modules'] = len(args.lengths)
        for name, value in (('link_mass', args.link_mass), ('length_scale', args.length_scale)):
            if value is not None:
                values[name] = value
        wanted = ('n_modules', 'lengths', 'link_mass', 'length_scale', 'max_joint_speed',
                  'max_joint_force')
        config = params.check({name: values[name] for name in wanted})
        text = chain_urdf(config.lengths, config.link_mass, config.length_scale,
                          config.max_joint_speed, config.max_joint_force, args.name)
    except ValueError as error:  # params.ConfigError is one
        print(f'mdc-urdf: {error}', file=sys.stderr)
        return 2
    if args.output is None:
        sys.stdout.write(text)
    else:
        try:
            args.output.write_text(text)
        except OSError as error:
            print(f'mdc-urdf: cannot write {args.output}: {error}', file=sys.stderr)
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
