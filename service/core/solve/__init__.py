"""Steps (ii)–(vii) of the paper (§2.4) for one reference point P_T-C: the inverse
kinematics of every finger, the wrist's orientation and the hand base, and the quality
measure Q = Q_hand · Q_fingertips · Q_height of §2.3 that scores the configuration."""
