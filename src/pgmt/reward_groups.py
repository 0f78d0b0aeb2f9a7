"""The reward groups of each stage, in the order of the reward's and the critic's columns: one
place that the env (which sums the terms into them) and the policy (one value head each) read."""

STAGE1_GROUPS: tuple[str, ...] = ("upper", "lower", "aux")
"""tracking pretraining: upper-body and lower-body tracking, auxiliary (regularisation)"""
STAGE2_GROUPS: tuple[str, ...] = ("upper", "lower", "terrain", "aux")
"""perception injection: the stage-1 groups and the terrain-interaction group"""
