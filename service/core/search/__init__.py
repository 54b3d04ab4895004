"""Steps (i) and (viii) of the paper (§2.4): the initial P_T-C from two circles, and the
greedy search of its neighbourhood for the configuration of highest Q."""
