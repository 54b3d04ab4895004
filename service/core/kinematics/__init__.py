"""Forward kinematics (paper §2.2): link poses of the hand's joint tree, point Jacobians,
where its collision geometry sits, and the height the hand leaves free above the grasp plane."""
