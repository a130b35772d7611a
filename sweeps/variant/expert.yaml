# @package _global_
# The expert flies the reference path (the tables' Human row): closed loop only, no training.
policy: expert
