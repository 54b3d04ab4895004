"""The hand (paper §2.1–2.2): its URDF and mapping file, the hand model they make, and the
canonical frames in which every hand takes the paper's structure (thumb, the fingers it
opposes, P_T-C at the thumb's connection to the palm)."""
