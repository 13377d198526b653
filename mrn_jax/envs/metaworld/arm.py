"""The Sawyer arm that carries the hand (``scene.compose_xml(hand="arm")``
builds its bodies from these rows).

In Meta-world the mocap body pulls the ``hand`` body through a weld, and the
hand is the end of a 7-joint arm (``right_j0`` .. ``right_j6``, each hinge
damped 10 N m s/rad, armature 0.001). The arm's weight, its reach and its
slow motion after a reset all come from this chain, so the arm mode builds
it from the original's compiled numbers instead of standing in for it.

``ARM_BODIES`` is the chain from the arm's base to ``hand`` plus the side
bodies of 1 g or more (the head), as MuJoCo compiles the original
(``python benchmarks/metaworld_reference/native.py arm`` prints these rows;
they are the same for all six tasks). Inertias are the compiled principal
moments in the compiled inertial frame (``ipos``/``iquat``), so the meshes
the original computes them from are not needed. The arm's geoms are left
out: of its links only the last one's mesh (``right_l6``) can collide in the
original, against geoms of another collision class than our tasks' objects,
and the gripper base is the hand's own ``hand_base_col``.
"""

from __future__ import annotations

# (name, parent, pos, quat, mass, ipos, iquat, principal inertia,
#  joint, joint range, damping, armature); joints are hinges about local z.
ARM_BODIES = (
    ('right_arm_base_link', 'base', (0, 0, 0), (1, 0, 0, 0), 2.0687, (-0.0006241, -2.8025e-05, 0.065404), (-0.209284989, 0.674440964, 0.227334988, 0.670557964), (0.00740351, 0.00681776, 0.00672942), None, None, None, None),
    ('right_l0', 'right_arm_base_link', (0, 0, 0.08), (1, 0, 0, 0), 5.3213, (0.024366, 0.010969, 0.14363), (0.894823336, 0.00899958338, -0.170275064, 0.412573155), (0.0651588, 0.0510944, 0.0186218), 'right_j0', (-3.0503, 3.0503), 10, 0.001),
    ('head', 'right_l0', (0, 0, 0.2965), (1, 0, 0, 0), 1.5795, (0.0053207, -2.6549e-05, 0.1021), (0.999993327, 7.08405231e-05, -0.00359857118, -0.000626247204), (0.0118334, 0.00827089, 0.00496574), None, None, None, None),
    ('right_l1', 'right_l0', (0.081, 0.05, 0.237), (0.5, -0.5, 0.5, 0.5), 4.505, (-0.0030849, -0.026811, 0.092521), (0.424888019, 0.89198704, 0.132364006, -0.0794296036), (0.0224339, 0.0221624, 0.0097097), 'right_j1', (-3.8, -0.5), 10, 0.001),
    ('right_l2', 'right_l1', (0, -0.14, 0.1425), (0.707106781, 0.707106781, 0, 0), 1.745, (-0.00016044, -0.014967, 0.13582), (0.707831236, -0.0524761175, 0.0516007172, 0.702537234), (0.0257928, 0.025506, 0.00292515), 'right_j2', (-3.0426, 3.0426), 10, 0.001),
    ('right_l3', 'right_l2', (0, -0.042, 0.26), (0.707106781, -0.707106781, 0, 0), 2.5097, (-0.0048135, -0.0281, -0.084154), (0.902998848, 0.385390935, -0.0880900852, 0.168246972), (0.0102404, 0.0096997, 0.00369622), 'right_j3', (-3.0439, 3.0439), 10, 0.001),
    ('right_l4', 'right_l3', (0, -0.125, -0.1265), (0.707106781, 0.707106781, 0, 0), 1.1136, (-0.0018844, 0.0069001, 0.1341), (0.803612454, 0.0312570177, -0.0298334169, 0.593582336), (0.0136549, 0.0135493, 0.00127353), 'right_j4', (-2.9761, 2.9761), 10, 0.001),
    ('right_l5', 'right_l4', (0, 0.031, 0.275), (0.707106781, -0.707106781, 0, 0), 1.5625, (0.0061133, -0.023697, 0.076416), (0.40407587, 0.913499706, 0.0473124848, 0.00158334949), (0.00474131, 0.00422857, 0.00190672), 'right_j5', (-2.9761, 2.9761), 10, 0.001),
    ('right_l6', 'right_l5', (0, -0.11, 0.1053), (0.06162481, 0.06163001, -0.704416114, 0.704416114), 0.3292, (-8.0726e-06, 0.0085838, -0.0049566), (0.479043822, 0.515635808, -0.513068809, 0.491321817), (0.000360258, 0.000311068, 0.000214974), 'right_j6', (-4.7124, 4.7124), 10, 0.001),
    ('right_hand', 'right_l6', (0, 0, 0.0245), (0.707106781, 0, 0, 0.707106781), 1e-08, (1e-08, 1e-08, 1e-08), (0.820473255, 0.339851106, -0.175920055, 0.424708132), (1e-08, 1e-08, 1e-08), None, None, None, None),
    ('hand', 'right_hand', (0, 0, 0.12), (-0.707106781, 0, 0.707106781, 0), 0, (0, 0, 0.12), (-0.707106781, 0, 0.707106781, 0), (0, 0, 0), None, None, None, None),
)
# The original's massless ``hand`` body has its inertial frame 0.12 m out
# along its local z. MuJoCo's constraint softness (``body_invweight0``, at
# qpos0) is computed at that point, so the weld's give under the arm's
# weight depends on it: 3.7 mm of sag at rest with it, 1.1 mm at the origin.
HAND_IPOS = ARM_BODIES[-1][5]
ARM_JOINTS = tuple(row[8] for row in ARM_BODIES if row[8] is not None)
# The original's mocap weld after ``reset_mocap_welds``: relpose at the
# mocap (position 0, quaternion (-1, 0, 0, 0)), torquescale 5, solref 0.02.
WELD_RELPOSE = (0, 0, 0, -1, 0, 0, 0)
WELD_TORQUESCALE = 5.0
WELD_TIMECONST = 0.02

