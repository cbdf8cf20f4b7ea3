"""Wall time and real-time factor of the monolithic open-loop reference run.

Run: python benchmarks/reference_speed.py [repeats]
Prints the wall time of each run, the simulated time and the real-time
factor (simulated seconds per wall second); compare runs made in one go.
"""
import sys
import time

from hm440.reference import open_loop


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    for i in range(n):
        t0 = time.perf_counter()
        cols, rows, log = open_loop()
        wall = time.perf_counter() - t0
        sim = rows[-1][0]
        print(f"run {i + 1}: {sim:.3f} s simulated, {len(rows)} steps of 1 ms, "
              f"wall {wall:.2f} s, real-time factor {sim / wall:.2f}, "
              f"{1e6 * wall / len(rows):.0f} us per step")


if __name__ == "__main__":
    main()
