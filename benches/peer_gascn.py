"""gascn as a peer of ../shared/bench/peer_bench.py (`--extra benches/peer_gascn.py`).

Wraps the installed wheel exactly as a user would call it: `gascn.knn` for the kNN graph (self
included, nearest first) and `gascn.chamfer` for nearest distances both ways in one call (both
kd-trees built and queried in parallel). Run through scripts/bench.
"""
import gascn


class Gascn:
    name = "gascn"

    def knn(self, points, k):
        return gascn.knn(points, k, include_self=True)

    def nn2(self, a, b, idx=False):
        r = gascn.chamfer(a, b)
        return r.dist_pred_to_gt, r.idx_pred_to_gt, r.dist_gt_to_pred, r.idx_gt_to_pred


PEERS = [Gascn]
