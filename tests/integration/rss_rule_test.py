#!/usr/bin/python3
"""The chaos soak's memory rules (rss_rule.py) on series whose verdict is known: a straight
line, outliers, a flat plateau with noise, leaks of known size (a ramp and a staircase), a
start-up rise, and the transient and high-water shapes the soak met (docs/chaos.md)."""
import os
import random
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rss_rule  # noqa: E402

LIFE_S = 600.0
LEVEL_KB = 60000.0


def shaped(f, noise_kB=600.0, seed=1):
    """A series every SERIES_S over LIFE_S: f(age) kB plus uniform noise of +-noise_kB."""
    rng = random.Random(seed)
    n = int(LIFE_S / rss_rule.SERIES_S) + 1
    return [[k * rss_rule.SERIES_S, f(k * rss_rule.SERIES_S) + rng.uniform(-noise_kB, noise_kB)]
            for k in range(n)]


def window_fraction(t):
    """Where age t falls in the window the growth is measured over: 0 at WARMUP_S, 1 at the end."""
    return (t - rss_rule.WARMUP_S) / (LIFE_S - rss_rule.WARMUP_S)


class TheilSen(unittest.TestCase):
    def test_a_straight_line_is_found_exactly(self):
        a, b = rss_rule.theil_sen([(x, 3.0 + 2.0 * x) for x in range(7)])
        self.assertAlmostEqual(a, 3.0)
        self.assertAlmostEqual(b, 2.0)

    def test_two_outliers_in_eleven_points_do_not_move_the_line(self):
        # 36 of the 55 slopes join two points on y = x, and the outliers' slopes fall on both
        # sides of 1: the median is 1 exactly.
        pts = [(x, float(x) + (100.0 if x in (3, 8) else 0.0)) for x in range(11)]
        a, b = rss_rule.theil_sen(pts)
        self.assertAlmostEqual(b, 1.0)
        self.assertAlmostEqual(a, 0.0)


class Growth(unittest.TestCase):
    def test_a_flat_series_with_noise_does_not_grow(self):
        for seed in range(5):
            g = rss_rule.growth(shaped(lambda t: LEVEL_KB, seed=seed))
            self.assertLess(abs(g), 0.01, seed)

    def test_a_leak_counts_in_full(self):
        for total in (0.05, 0.10, 0.12, 0.30):
            s = shaped(lambda t: LEVEL_KB * (1 + total * window_fraction(t)))
            self.assertAlmostEqual(rss_rule.growth(s), total, delta=0.01, msg=total)
        self.assertGreaterEqual(
            rss_rule.growth(shaped(lambda t: LEVEL_KB * (1 + 0.12 * window_fraction(t)))),
            rss_rule.MAX_GROWTH)

    def test_a_staircase_leak_is_caught(self):
        # +2.5 % every 100 s after the warm-up: 12.5 % by the end, in five steps.
        s = shaped(lambda t: LEVEL_KB * (1 + 0.025 * max(0, int((t - rss_rule.WARMUP_S) // 100))))
        self.assertGreaterEqual(rss_rule.growth(s), rss_rule.MAX_GROWTH)

    def test_the_start_up_rise_is_not_growth(self):
        # 45 MB at the start, 56 MB by 90 s, then flat: a worker under the hostile peer.
        s = shaped(lambda t: 45000.0 + 11000.0 * min(t, 90.0) / 90.0)
        self.assertLess(abs(rss_rule.growth(s)), 0.01)

    def test_a_transient_late_in_life_is_not_growth_but_is_bounded(self):
        # Seed 771203's witness: 60 MB, then 68.2 MB for 54 s at 495 to 549 s, then 61 MB.
        def f(t):
            return 68200.0 if 495 <= t < 549 else (LEVEL_KB if t < 495 else 61500.0)
        s = shaped(f)
        self.assertLess(rss_rule.growth(s), 0.05)
        self.assertAlmostEqual(rss_rule.peak_ratio(s), 68200.0 / LEVEL_KB, delta=0.02)
        self.assertLess(rss_rule.peak_ratio(s), rss_rule.PEAK_RATIO)

    def test_a_peak_above_the_ratio_is_seen(self):
        s = shaped(lambda t: 2.0 * LEVEL_KB if 300 <= t < 320 else LEVEL_KB)
        self.assertGreater(rss_rule.peak_ratio(s), rss_rule.PEAK_RATIO)
        self.assertLess(abs(rss_rule.growth(s)), 0.01)

    def test_a_series_too_short_after_the_warm_up_has_no_verdict(self):
        short = [[k * rss_rule.SERIES_S, LEVEL_KB] for k in range(int(rss_rule.WARMUP_S / 5) + 5)]
        self.assertIsNone(rss_rule.growth(short))
        self.assertIsNone(rss_rule.peak_ratio(short))


class Series(unittest.TestCase):
    def test_each_interval_keeps_its_highest_sample(self):
        samples = [(10.0, 1), (11.0, 5), (14.9, 3), (15.0, 2), (21.0, 7)]
        self.assertEqual(rss_rule.series(samples, 10.0), [[0.0, 5], [5.0, 2], [10.0, 7]])


if __name__ == "__main__":
    unittest.main()
