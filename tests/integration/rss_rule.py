"""The chaos soak's memory rules (issue 16 item 4; docs/chaos.md), apart from the soak so that
rss_rule_test.py can try them on series whose verdict is known.

A series is a list of [seconds since the instance started, VmRSS kB], one point per SERIES_S
(the highest sample of each interval), as the soak's JSON records it: every verdict can be
recomputed from that file.

Growth, per instance that lived MIN_LIFE_S or more (the witness worker always does): the
Theil-Sen line (the median of the slopes between every two points) through the series after
WARMUP_S, from its value at the first point to its value at the last, relative to the first.
A leak, which raises the memory steadily, counts in full: 10 % over the window reads 10 %.
A transient working set (the witness at 68 MB for 54 s among 60 MB, while the service was
restarted seven times, seed 771203) moves the median slope little, where the highest sample of
the last third, the rule before, counted it as growth. A high-water mark reached late (a pool
that keeps the slots a burst needed) is not growth either; PEAK_RATIO bounds it.

Peak: no instance's highest point after WARMUP_S above PEAK_RATIO times its median after
WARMUP_S (for the long-lived instances), or, for a worker that was killed, stopped or cut,
above PEAK_RATIO times the witness's median (the same program under the same flood, never
touched): item 5's 1.5 times an undisturbed process.
"""
import statistics

SERIES_S = 5.0
WARMUP_S = 100.0
MIN_LIFE_S = 250.0
MAX_GROWTH = 0.10
PEAK_RATIO = 1.5
MIN_POINTS = 10


def series(samples, t0):
    """[[age, kB]] from [(t, kB)] sampled about once a second: the highest of each SERIES_S."""
    top = {}
    for t, r in samples:
        k = int((t - t0) // SERIES_S)
        top[k] = max(top.get(k, 0), r)
    return [[k * SERIES_S, r] for k, r in sorted(top.items())]


def theil_sen(points):
    """(intercept, slope) of the Theil-Sen line through [(x, y)] (at least two distinct x)."""
    slopes = [(y2 - y1) / (x2 - x1) for i, (x1, y1) in enumerate(points)
              for x2, y2 in points[i + 1:] if x2 != x1]
    slope = statistics.median(slopes)
    return statistics.median(y - slope * x for x, y in points), slope


def after_warmup(s):
    return [(t, r) for t, r in s if t >= WARMUP_S]


def growth(s):
    """The trend's growth over the series after WARMUP_S (None if fewer than MIN_POINTS)."""
    pts = after_warmup(s)
    if len(pts) < MIN_POINTS:
        return None
    a, b = theil_sen(pts)
    first, last = a + b * pts[0][0], a + b * pts[-1][0]
    return (last - first) / first


def median_after_warmup(s):
    pts = after_warmup(s)
    return statistics.median(r for _, r in pts) if len(pts) >= MIN_POINTS else None


def peak_ratio(s):
    """Highest point after WARMUP_S over the median after WARMUP_S (None if too short)."""
    m = median_after_warmup(s)
    return None if m is None else max(r for _, r in after_warmup(s)) / m
