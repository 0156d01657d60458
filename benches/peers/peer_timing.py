"""The timing loop every network peer of `sheepdog bench` shares."""
import time


def time_batches(once, runs):
    """Milliseconds of each of `runs` calls of `once`, after one warm-up call."""
    once()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        once()
        times.append((time.perf_counter() - t) * 1e3)
    return times
