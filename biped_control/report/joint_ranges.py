"""
Table 2 of the paper (joint ranges, human and robot) against the configured joint limits.

Table 2 labels its rows "joint 1 roll, joint 2 pitch, joint 3 yaw" while the DH table makes
joint 1 hip pitch, joint 2 hip yaw and joint 3 hip roll (DESIGN.md §1); the configured limits
take its robot ranges in the order that keeps the paper's own sweep (eqs. 11–15) inside them.
:func:`joint_ranges` finds, for each DH joint, the Table 2 row whose robot range the config
holds, and puts the human range of that row beside it; it then computes what that
reconciliation does to the robot: how far the sweep turns the hip-yaw joint and where the
toe ends at the sweep's goal pose, relative to the hip.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from biped_control.config import RobotDescription
from biped_control.kinematics import LegKinematics

#: Table 2 as printed: (row label, human leg range [deg], lower-body (robot) range [deg]).
TABLE2 = (
    ('waist joint 1 "roll"', (-15.0, 130.0), (-15.0, 100.0)),
    ('waist joint 2 "pitch"', (-30.0, 45.0), (0.0, 45.0)),
    ('waist joint 3 "yaw"', (-45.0, 50.0), (-45.0, 45.0)),
    ('knee joint 4', (-10.0, 155.0), (0.0, 120.0)),
    ('ankle joint 5', (-20.0, 50.0), (-20.0, 40.0)),
)
#: What each DH joint does (DESIGN.md §1, read off Table 1).
DH_ROLES = ('hip pitch', 'hip yaw', 'hip roll', 'knee', 'ankle')


def joint_ranges(description: RobotDescription) -> dict[str, Any]:
    """
    Return the report's joint-range section: Table 2's rows per DH joint and the side effects.

    Each DH joint gets the Table 2 row whose robot range equals its configured limits (None
    when no row matches: then the config does not take its limits from Table 2), the human
    range of that row and whether the configured range lies inside it. Side effects, from
    the configured limits and the DH chain: the hip-yaw travel of the sweep [deg] and the
    right toe's position at the goal pose (all joints on their upper limits) relative to
    the hip, DH frame 1's origin [m, torso axes].
    """
    lower = np.asarray(description.joint_lower_limits_deg, dtype=float)
    upper = np.asarray(description.joint_upper_limits_deg, dtype=float)
    joints = []
    for i, role in enumerate(DH_ROLES):
        row = next((k for k, (_, _, robot) in enumerate(TABLE2)
                    if np.allclose(robot, (lower[i], upper[i]), atol=1e-9)), None)
        label, human = (TABLE2[row][0], TABLE2[row][1]) if row is not None else (None, None)
        joints.append({
            'dh_joint': i + 1, 'role': role,
            'limits_deg': [float(lower[i]), float(upper[i])],
            'table2_row': label, 'human_deg': None if human is None else list(human),
            'inside_human_range': None if human is None else bool(
                human[0] <= lower[i] and upper[i] <= human[1]),
        })
    frames = LegKinematics(description, 'right').link_frames(description.upper_limits,
                                                             'torso')
    toe, hip = frames[5, :3, 3], frames[1, :3, 3]
    yaw = DH_ROLES.index('hip yaw')
    return {
        'joints': joints,
        'hip_yaw_travel_deg': float(upper[yaw] - lower[yaw]),
        'goal_pose_deg': [float(v) for v in upper],
        'goal_toe_minus_hip_m': [float(v) for v in toe - hip],
        'method': "Table 2 row matched to each DH joint by its robot range; toe and hip "
                  '(DH frame 1 origin) of the right leg at the upper limits, torso frame',
    }
