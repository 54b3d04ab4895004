"""Executing a grasp (beyond the paper, which stops at the contact configuration): the
pre-grasp and squeeze postures and the wrist's approach of a solved configuration."""
