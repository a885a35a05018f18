"""The learning core: feature sets, the numpy network and its in-flight adaptation, pruning.

`dataset` (flies the SITL batch mode) and `maml` (torch) belong to the offline stage and are
imported only by the commands that need them.
"""
