# @package _global_
# Training budget as the dataclass defaults give it (see pgmt.runconfig.RunConfig).
