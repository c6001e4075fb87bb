"""The hand-level solver: six module orientations + profile -> joint angles -> keypoints.

- `chains`: where each IMU sits in the kinematic tree, the two-axis decomposition of a
  segment's orientation relative to the hand, and the coupling split into joint angles.
- `heading`: the relative-heading drift filter (no magnetometer) that keeps every finger
  module's heading consistent with the hand module's, from the joints' constraints.
"""
